"""A rollout beside its tree, the active root-to-leaf path lit at every step (thesis 2.3.3).

The thesis argues for trees because their decisions can be followed; this animation lets a
reader follow them: on the left the environment as rendered by Gymnasium, on the right the
tree, with the splits and the leaf that choose the current action drawn in vermillion.
Frame t shows the state after t steps and the path that picks action t.

The episode is played twice with the same seed (policies and envs are deterministic given
the seed): once without rendering to learn its length and its leaves, then again rendering
only the kept steps (at most `max_frames`, evenly spaced). Everything runs headless: the
figure is drawn with matplotlib's Agg canvas and pygame gets ``SDL_VIDEODRIVER=dummy``.

Which episode: by default the run's first test episode (``eval.csv``). On Pendulum the
default is the first test seed of the run whose pendulum starts hanging down (initial
angle within `HANGING_TOL` of pi; Pendulum-v1 draws the angle uniformly in [-pi, pi], so
about one test seed in ten qualifies), so the animation shows the swing-up and not only
the balancing. It is a real test episode, not a state set by hand.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tree_es.fitness import episode_seeds
from tree_es.modelfile import Agent, load_model
from tree_es.records import read_run_record
from tree_es.tree import Node, Tree, prune_unvisited

from .replay import evenly_spaced, leaf_paths, replay

HANGING_TOL = 0.3
"""Pendulum: an episode starts hanging down when |initial angle| >= pi - HANGING_TOL (rad)."""

MAX_BYTES = 2 * 2**20
"""The GIF is thinned (every other frame, then half the pixels) until it fits."""

LIT, DIM, LEAF = "#D55E00", "#BBBBBB", "#0072B2"  # Okabe-Ito vermillion, grey, blue


@dataclass(frozen=True)
class TreeAnimation:
    """The written GIF and, per frame, the step shown, the active leaf and its lit path."""

    path: Path
    steps: list[int]
    leaves: list[int]  # pre-order index of the leaf choosing the action at that step
    paths: list[tuple[int, ...]]  # pre-order indices of the lit nodes, root first
    seed: int
    ret: float
    length: int
    n_bytes: int
    drawn: tuple[int, ...] = ()  # pre-order indices of the nodes drawn (all unless pruned)

    def __fspath__(self) -> str:
        return str(self.path)


# ---- which episode ---------------------------------------------------------------------------------
def initial_angle(obs: np.ndarray) -> float:
    """Pendulum's angle from upright (rad, in [-pi, pi]) from an observation (cos, sin, velocity)."""
    return float(math.atan2(obs[1], obs[0]))


def hanging_seed(env_id: str, env_kwargs: dict | None, seeds: Iterable[int], tol: float = HANGING_TOL) -> int:
    """The first of `seeds` whose Pendulum episode starts within `tol` of hanging straight down."""
    from tree_es.policy import make_env

    env = make_env(env_id, env_kwargs)
    try:
        for seed in seeds:
            obs, _ = env.reset(seed=int(seed))
            if abs(initial_angle(obs)) >= math.pi - tol:
                return int(seed)
    finally:
        env.close()
    raise ValueError(f"{env_id}: none of the seeds starts within {tol} rad of hanging down")


def _candidate_seeds(tree_json: Path, n: int = 1000) -> list[int]:
    """The run's test seeds: eval.csv's first, then more of the same stream."""
    import pandas as pd

    run = tree_json.parent
    seeds: list[int] = []
    if (run / "eval.csv").is_file():
        seeds = pd.read_csv(run / "eval.csv")["seed"].astype(np.int64).tolist()
    run_seed = (read_run_record(run) or {}).get("seed", 0)
    more = [int(s) for s in episode_seeds(int(run_seed), "test", 0, n)]
    return list(dict.fromkeys(seeds + more))


def _starts_down(env_id: str, start: str) -> bool:
    if start not in ("auto", "down", "reset"):
        raise ValueError(f"start: {start!r} is not one of auto, down, reset")
    return start == "down" or (start == "auto" and env_id.split("/")[-1].startswith("Pendulum"))


# ---- the tree diagram --------------------------------------------------------------------------------
def tree_positions(tree: Tree) -> dict[int, tuple[float, float]]:
    """(x, y) per pre-order index: leaves evenly spaced left to right, parents centred, y = -depth."""
    pos: dict[int, tuple[float, float]] = {}
    next_x = [0.0]

    def place(node: Node, depth: int) -> float:
        if node.is_leaf:
            x = next_x[0]
            next_x[0] += 1.0
        else:
            x = (place(node.left, depth + 1) + place(node.right, depth + 1)) / 2  # type: ignore[arg-type]
        pos[node.index] = (x, -float(depth))
        return x

    place(tree.root, 0)
    return pos


def _node_label(node: Node, i: int, action_names: Sequence[str], discrete: bool) -> str:
    if not node.is_leaf:
        return f"split {i}"
    if node.fn.name == "constant":
        w = node.fn.weights
        act = action_names[int(np.argmax(w))] if discrete else ", ".join(f"{v:.2g}" for v in w)
        return f"leaf {i}\n{act}"
    return f"leaf {i}\n{node.fn.name}"


class _Diagram:
    """The env frame and the tree on one Agg figure, restyled per frame."""

    def __init__(
        self,
        tree: Tree,
        action_names: Sequence[str],
        discrete: bool,
        image: np.ndarray,
        dpi: int,
        names: Sequence[int] | None = None,
    ) -> None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        nodes = list(tree.nodes())
        names = list(range(len(nodes))) if names is None else list(names)  # drawn position -> saved index
        pos = {names[i]: xy for i, xy in tree_positions(tree).items()}
        width = max(x for x, _ in pos.values()) + 1
        self.fig = Figure(figsize=(8.0, 3.4), dpi=dpi)
        self.canvas = FigureCanvasAgg(self.fig)
        ax_env = self.fig.add_axes((0.0, 0.08, 0.45, 0.9))
        ax_tree = self.fig.add_axes((0.47, 0.08, 0.52, 0.9))
        self.image = ax_env.imshow(image, interpolation="nearest")
        ax_env.set_axis_off()
        ax_tree.set_axis_off()
        ax_tree.set_xlim(-0.6, width - 0.4)
        ax_tree.set_ylim(-tree.depth - 0.6, 0.6)
        self.edges: dict[int, Any] = {}
        for n in nodes:
            i = names[n.index]
            if n.parent is not None:
                p = names[n.parent.index]
                (line,) = ax_tree.plot([pos[p][0], pos[i][0]], [pos[p][1], pos[i][1]], color=DIM, lw=1.5, zorder=1)
                self.edges[i] = line
        size = 7 if len(nodes) <= 15 else 5
        self.edge_colors = {names[n.index]: LEAF if n.is_leaf else DIM for n in nodes}
        self.boxes = {
            i: ax_tree.text(
                *pos[i],
                _node_label(n, i, action_names, discrete),
                ha="center",
                va="center",
                fontsize=size,
                zorder=2,
                bbox=dict(boxstyle="round,pad=0.3", fc="white", ec=self.edge_colors[i], lw=1.2),
            )
            for n in nodes
            for i in [names[n.index]]
        }
        self.drawn = tuple(names)
        self.caption = self.fig.text(0.5, 0.02, "", ha="center", va="bottom", fontsize=8)

    def draw(self, image: np.ndarray, lit: Sequence[int], caption: str) -> np.ndarray:
        self.image.set_data(image)
        on = set(lit)
        for i, line in self.edges.items():
            line.set_color(LIT if i in on else DIM)
            line.set_linewidth(3.0 if i in on else 1.5)
        for i, box in self.boxes.items():
            patch = box.get_bbox_patch()
            assert patch is not None  # every box is drawn with a bbox
            patch.set_facecolor("#F6D2B8" if i in on else "white")
            patch.set_edgecolor(LIT if i in on else self.edge_colors[i])
        self.caption.set_text(caption)
        self.canvas.draw()
        return np.asarray(self.canvas.buffer_rgba())[..., :3].copy()


# ---- playing and writing -------------------------------------------------------------------------------
def _play(
    agent: Agent, tree: Tree, seed: int, keep: set[int] | None, max_steps: int | None
) -> tuple[list[int], list[np.ndarray], float, list[Any]]:
    """Leaves and actions of every step; frames of the kept steps (None: no rendering)."""
    leaves: list[int] = []
    frames: list[np.ndarray] = []
    actions: list[Any] = []
    ret = 0.0
    for step in replay(agent, seed, tree=tree, inputs=agent.adapter.inputs, render=keep, max_steps=max_steps):
        if step.final:
            break
        leaves.append(step.leaf)
        if step.frame is not None:
            frames.append(step.frame)
        actions.append(step.action)
        ret += step.reward
    return leaves, frames, ret, actions


def _write_gif(out: Path, frames: list[np.ndarray], fps: float) -> int:
    import imageio.v3 as iio

    iio.imwrite(out, np.stack(frames), extension=".gif", duration=1000.0 / fps, loop=0)
    return out.stat().st_size


def animate_tree_rollout(
    tree_json_path: str | Path,
    out_gif: str | Path,
    env_id: str | None = None,
    env_kwargs: dict | None = None,
    seed: int | None = None,
    max_frames: int = 120,
    fps: float = 12.0,
    start: str = "auto",
    max_steps: int | None = None,
    dpi: int = 80,
    max_bytes: int = MAX_BYTES,
    prune: bool = True,
) -> TreeAnimation:
    """A GIF of one episode beside the tree with the active path lit; returns what it drew.

    `env_id`/`env_kwargs` default to the model file's; `seed` to the run's first test seed,
    or with `start` "down" (the default "auto" on Pendulum) to its first test seed that
    starts hanging down. The frames are at most `max_frames` evenly spaced steps; the GIF is
    thinned until it is at most `max_bytes`. With `prune`, subtrees reached neither on the
    stored test visits nor in this episode are left out of the drawing (a split that always
    went one way goes with them); nodes keep their saved pre-order numbers. The result works
    as a path (os.PathLike).
    """
    tree_json_path, out = Path(tree_json_path), Path(out_gif)
    agent, tree, meta = _agent(tree_json_path, env_id, env_kwargs)
    if seed is None:
        candidates = _candidate_seeds(tree_json_path)
        seed = (
            hanging_seed(agent.env_id, agent.env_kwargs, candidates)
            if _starts_down(agent.env_id, start)
            else candidates[0]
        )
    leaves, _, ret, actions = _play(agent, tree, seed, None, max_steps)
    steps = evenly_spaced(len(leaves), max_frames)
    _, images, ret2, _ = _play(agent, tree, seed, set(steps), max_steps)
    if not math.isclose(ret, ret2, rel_tol=1e-9, abs_tol=1e-9):
        raise RuntimeError(f"{agent.env_id} seed {seed}: the rendered replay differs (return {ret2} vs {ret})")
    paths = leaf_paths(tree)
    drawn_tree, drawn = _pruned(tree, meta, leaves, paths) if prune else (tree, None)
    diagram = _Diagram(drawn_tree, agent.adapter.action_names, agent.adapter.discrete, images[0], dpi, drawn)
    frames = [
        diagram.draw(image, paths[leaves[t]], _caption(agent, seed, t, leaves[t], actions[t]))
        for t, image in zip(steps, images)
    ]
    out.parent.mkdir(parents=True, exist_ok=True)
    n_bytes = _write_gif(out, frames, fps)
    while n_bytes > max_bytes and len(steps) > 2:
        keep = list(range(0, len(steps), 2))  # fewer frames: the motion still reads
        steps, frames = [steps[i] for i in keep], [frames[i] for i in keep]
        fps = max(fps / 2, 4.0)
        n_bytes = _write_gif(out, frames, fps)
    shown = [leaves[t] for t in steps]
    return TreeAnimation(
        out, steps, shown, [paths[leaf] for leaf in shown], int(seed), ret, len(leaves), n_bytes, diagram.drawn
    )


def _agent(tree_json_path: Path, env_id: str | None, env_kwargs: dict | None) -> tuple[Agent, Tree, dict]:
    """The saved tree as an agent, on its own env unless another is given."""
    model, meta = load_model(tree_json_path)
    if not hasattr(model, "tree"):
        raise ValueError(f"{tree_json_path}: an {model.kind} has no tree to animate")
    meta = {
        **meta,
        "env": env_id or meta["env"],
        "env_kwargs": meta.get("env_kwargs") if env_kwargs is None else env_kwargs,
    }
    return Agent(model, meta), model.tree, meta


def _pruned(tree: Tree, meta: dict, leaves: list[int], paths: dict) -> tuple[Tree, list[int]]:
    """The tree without the subtrees reached neither on the stored test visits nor in this episode."""
    counts = np.zeros(tree.n_nodes, dtype=np.int64)
    if meta.get("visits") is not None:
        counts += np.asarray(meta["visits"], dtype=np.int64)
    for leaf in leaves:
        counts[list(paths[leaf])] += 1
    return prune_unvisited(tree, counts.tolist(), return_index=True)


def _caption(agent: Agent, seed: int, t: int, leaf: int, act: Any) -> str:
    names = agent.adapter.action_names
    if agent.adapter.discrete:
        what = names[int(act)]
    else:
        what = ", ".join(f"{a} {v:+.2f}" for a, v in zip(names, np.atleast_1d(act)))
    return f"{agent.env_id}, seed {seed}: step {t}, leaf {leaf}, action {what}"


def animate_run(run: str | Path, out_gif: str | Path, **kwargs: Any) -> TreeAnimation:
    """`animate_tree_rollout` of a run folder's tree.json (its env, its test seeds)."""
    run = Path(run)
    nsteps = None
    if (run / "run.json").is_file():
        nsteps = int(((read_run_record(run) or {}).get("config") or {}).get("nsteps", 0)) or None
    kwargs.setdefault("max_steps", nsteps)
    return animate_tree_rollout(run / "tree.json", out_gif, **kwargs)
