"""One replay of a saved policy's episode, step by step, for everything that shows one.

`replay` plays an episode on gymnasium and yields a `Step` per state: the raw observation
the policy saw, the leaf that chose the action and its root-to-leaf path (trees), the
action, the reward it earned and, when asked, the rendered frame of that state. The state
after the last action comes last, with no action (`Step.final`). Rollout filmstrips and
GIFs, tree animations, the interpretation traces and the switch counts are all read from
this one loop, so they show the same episode the same way.
"""

from __future__ import annotations

import os
from collections.abc import Container, Iterator
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from ..tree import Tree


class Agent(Protocol):
    """What a replay needs of a policy; `tree_es.modelfile.Agent` is one."""

    env_id: str
    env_kwargs: dict
    wrappers: tuple

    def act(self, obs: np.ndarray) -> Any: ...


@dataclass(frozen=True)
class Step:
    """One state of an episode: t actions taken before it (0 = after reset)."""

    t: int
    obs: np.ndarray
    leaf: int  # pre-order index of the leaf that acts here (-1: not a tree, or the final state)
    path: tuple[int, ...]  # pre-order indices from the root to that leaf
    action: Any  # None in the final state
    reward: float  # what the action earned (0.0 in the final state)
    frame: np.ndarray | None  # the rendered state, where asked
    final: bool = False


def leaf_paths(tree: Tree) -> dict[int, tuple[int, ...]]:
    """Pre-order leaf index -> pre-order indices of its root-to-leaf path."""
    out: dict[int, tuple[int, ...]] = {}
    for leaf in tree.leaves():
        path, node = [], leaf  # type: list[int], Any
        while node is not None:
            path.append(node.index)
            node = node.parent
        out[leaf.index] = tuple(reversed(path))
    return out


def evenly_spaced(count: int, n: int) -> list[int]:
    """At most n distinct indices of 0 .. count - 1, evenly spaced, both ends kept: (11, 3) -> [0, 5, 10]."""
    if count <= 1:
        return [0]
    return sorted({int(round(x)) for x in np.linspace(0, count - 1, min(n, count))})


def replay(
    agent: Agent,
    seed: int,
    *,
    tree: Tree | None = None,
    inputs: Any = None,
    render: Container[int] | None = None,
    max_steps: int | None = None,
) -> Iterator[Step]:
    """The episode of `agent` on `seed`, one `Step` per state. With `tree` (and the policy's
    `inputs` map of raw observations), each step names its leaf and path; `render` holds the
    steps whose frame is drawn (None: the env renders nothing); `max_steps` cuts the episode."""
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")  # pygame must not look for a display
    from ..policy import make_env

    env = make_env(
        agent.env_id, agent.env_kwargs, render_mode="rgb_array" if render is not None else None, wrappers=agent.wrappers
    )
    routes = leaf_paths(tree) if tree is not None else {}
    try:
        obs, _ = env.reset(seed=int(seed))
        t, done = 0, False
        while not done and (not max_steps or t < max_steps):
            frame = np.asarray(env.render()) if render is not None and t in render else None
            leaf = tree.leaf_for(inputs(obs) if inputs is not None else obs).index if tree is not None else -1
            act = agent.act(obs)
            nxt, reward, terminated, truncated, _ = env.step(act)
            yield Step(t, obs, leaf, routes.get(leaf, ()), act, float(reward), frame)
            obs, t, done = nxt, t + 1, terminated or truncated
        frame = np.asarray(env.render()) if render is not None and t in render else None
        yield Step(t, obs, -1, (), None, 0.0, frame, final=True)
    finally:
        env.close()
