"""The one replay of a saved policy (tree_es.study.replay): states, leaves, paths, frames."""

from __future__ import annotations

import os

import gymnasium as gym
import numpy as np
import pytest
from test_interpret import cart_tree, meta_of

from tree_es.modelfile import Agent
from tree_es.models import TreeModel
from tree_es.study.replay import evenly_spaced, leaf_paths, replay

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")


@pytest.mark.parametrize(
    ("count", "n", "steps"),
    [
        (11, 3, [0, 5, 10]),
        (3, 5, [0, 1, 2]),
        (1, 4, [0]),
        (0, 4, [0]),
        (101, 5, [0, 25, 50, 75, 100]),
        (30, 6, [0, 6, 12, 17, 23, 29]),
        (3, 10, [0, 1, 2]),
    ],
)
def test_evenly_spaced(count: int, n: int, steps: list[int]) -> None:
    assert evenly_spaced(count, n) == steps


def test_a_replay_is_the_episode_with_its_leaves_paths_and_asked_frames() -> None:
    model = TreeModel(cart_tree())
    agent = Agent(model, meta_of(model))
    steps = list(replay(agent, 7, tree=model.tree, inputs=agent.adapter.inputs, render={0, 3}))
    env = gym.make("CartPole-v1")
    obs, _ = env.reset(seed=7)
    rewards = []
    for step in steps[:-1]:
        np.testing.assert_array_equal(step.obs, obs)
        assert step.leaf == model.tree.leaf_for(obs).index and step.path == leaf_paths(model.tree)[step.leaf]
        obs, r, term, trunc, _ = env.step(step.action)
        rewards.append(r)
    assert [s.reward for s in steps[:-1]] == rewards and term or trunc
    last = steps[-1]
    assert last.final and last.action is None and last.t == len(steps) - 1
    np.testing.assert_array_equal(last.obs, obs)
    assert [s.t for s in steps if s.frame is not None] == [0, 3]
    assert steps[0].frame is not None and steps[0].frame.ndim == 3
    assert all(s.frame is None for s in replay(agent, 7, max_steps=5)) and len(list(replay(agent, 7, max_steps=5))) == 6
