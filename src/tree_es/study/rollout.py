"""Pictures of a trained policy at work: a filmstrip and a GIF of one test episode.

The thesis shows the lander at the start, mid-flight and landed (its Figure 2.1); this
module makes that picture for the run each environment's tree figure shows, from the run
folder alone. The episode is one of the run's ``eval.csv`` (same seed: the first, or on
Pendulum the first that starts hanging down, `shown_episode`), replayed with
``render_mode="rgb_array"`` and no display (``SDL_VIDEODRIVER=dummy``).

An episode is played twice: once without rendering to learn its length, then again, with
the same seed, rendering only the frames that are kept. Policies and environments are
deterministic given the seed, so both plays are the same episode; the second play's
return is checked against the first. This keeps memory flat for the 1,600-step walker.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from .replay import Agent, evenly_spaced, replay

log = logging.getLogger(__name__)

GIF_MAX_BYTES = 3 * 2**20
"""The GIF is made smaller (fewer frames, then fewer pixels) until it fits."""


@dataclass(frozen=True)
class Episode:
    """Kept frames of one episode with the step each shows (0 = after reset)."""

    frames: list[np.ndarray]
    steps: list[int]
    ret: float
    length: int
    seed: int


def _play(agent: Agent, seed: int, keep: set[int] | None, max_steps: int | None) -> Episode:
    """Play one episode; render the steps in `keep` (None: render nothing)."""
    frames, steps, ret, t = [], [], 0.0, 0
    for step in replay(agent, seed, render=keep, max_steps=max_steps):
        if step.frame is not None:
            frames.append(step.frame)
            steps.append(step.t)
        ret += step.reward
        t = step.t
    return Episode(frames, steps, ret, t, int(seed))


def record_episode(
    agent: Agent, seed: int, n_frames: int = 5, gif_frames: int = 60, max_steps: int | None = None
) -> tuple[Episode, Episode]:
    """The filmstrip's and the GIF's frames of one episode (the same play, rendered once)."""
    probe = _play(agent, seed, None, max_steps)
    strip_steps = evenly_spaced(probe.length + 1, n_frames)  # the states 0 .. length
    gif_steps = evenly_spaced(probe.length + 1, gif_frames)
    full = _play(agent, seed, set(strip_steps) | set(gif_steps), max_steps)
    if full.length != probe.length or not math.isclose(full.ret, probe.ret, rel_tol=1e-9, abs_tol=1e-9):
        log.warning(
            "%s seed %d: replay differs (length %d vs %d, return %.6g vs %.6g); frames are of the replay",
            agent.env_id,
            seed,
            full.length,
            probe.length,
            full.ret,
            probe.ret,
        )
    by_step = dict(zip(full.steps, full.frames))

    def pick(steps: Sequence[int]) -> Episode:
        kept = [s for s in steps if s in by_step]
        return Episode([by_step[s] for s in kept], kept, full.ret, full.length, full.seed)

    return pick(strip_steps), pick(gif_steps)


def filmstrip(episode: Episode, out_pdf: str | Path, out_png: str | Path, title: str = "", dpi: int = 150) -> None:
    """Frames side by side, each labelled with its step, as PDF and PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(episode.frames)
    h, w = episode.frames[0].shape[:2]
    # Drawn at the width of a printed page, so the labels print at their font size.
    width = 7.0
    height = width / n * h / max(w, 1) + 0.3 + (0.3 if title else 0)
    fig, axes = plt.subplots(1, n, figsize=(width, height), squeeze=False)
    for ax, frame, step in zip(axes[0], episode.frames, episode.steps):
        ax.imshow(frame, interpolation="nearest")
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(f"step {step}", fontsize=8)
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    for out in (out_pdf, out_png):
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out, dpi=dpi)
    plt.close(fig)


def _shrink(frame: np.ndarray, stride: int) -> np.ndarray:
    return np.ascontiguousarray(frame[::stride, ::stride, :3])


def write_gif(
    episode: Episode, out_gif: str | Path, fps: float = 15.0, stride: int = 2, max_bytes: int = GIF_MAX_BYTES
) -> int:
    """An animated GIF of the frames (every `stride`-th pixel), looping; returns its size."""
    import imageio.v3 as iio

    out = Path(out_gif)
    out.parent.mkdir(parents=True, exist_ok=True)
    frames = list(episode.frames)
    while True:
        iio.imwrite(
            out, np.stack([_shrink(f, stride) for f in frames]), extension=".gif", duration=1000.0 / fps, loop=0
        )
        size = out.stat().st_size
        if size <= max_bytes or (len(frames) <= 2 and stride >= 8):
            return size
        if len(frames) > 20:
            frames = frames[::2]  # fewer frames first: the motion still reads
        else:
            stride *= 2


def best_runs(summary_csv: str | Path | pd.DataFrame) -> pd.DataFrame:
    """One row per env (indexed by slug): the run its tree figure shows
    (tree_es.study.aggregate.shown_run: the best tree run, else the best run)."""
    from .aggregate import shown_run
    from .paper.data import load_summary

    frame = load_summary(summary_csv if isinstance(summary_csv, pd.DataFrame) else pd.read_csv(summary_csv))
    rows = {slug: shown_run(frame, slug) for slug in dict.fromkeys(frame["slug"])}
    return pd.DataFrame(
        [r for r in rows.values() if r is not None],
        index=pd.Index([k for k, r in rows.items() if r is not None], name="slug"),
    )


def run_dir(runs_dir: str | Path, experiment: str, seed: int) -> Path:
    """The run folder of (experiment, seed): ``{runs_dir}/{experiment}/seed{seed}``."""
    return Path(runs_dir) / str(experiment) / f"seed{int(seed)}"


def shown_episode(run: str | Path, agent: Agent) -> tuple[int, float]:
    """(seed, logged return) of the test episode the pictures show: the first of eval.csv, or
    on Pendulum the first that starts hanging down, since the swing-up is the task there
    (tree_es.study.animate.hanging_seed; the first episode when none does)."""
    episodes = pd.read_csv(Path(run) / "eval.csv")
    row = episodes.iloc[0]
    if agent.env_id.split(":")[-1].startswith("Pendulum"):
        from .animate import hanging_seed

        try:
            seed = hanging_seed(agent.env_id, agent.env_kwargs, episodes["seed"].astype(int))
            row = episodes[episodes["seed"].astype(int) == seed].iloc[0]
        except ValueError:
            pass
    return int(row["seed"]), float(row["return"]) if "return" in row else math.nan


def rollout_run(
    run: str | Path,
    out_pdf: str | Path,
    out_png: str | Path,
    out_gif: str | Path,
    agent: Agent | None = None,
    n_frames: int = 5,
    gif_frames: int = 60,
    fps: float = 15.0,
    name: str | None = None,
) -> Episode:
    """Filmstrip (PDF, PNG) and GIF of one test episode of a run (`shown_episode`); returns
    the strip's episode."""
    run = Path(run)
    if agent is None:
        from ..modelfile import load_agent

        agent = load_agent(run / "tree.json")
    seed, logged = shown_episode(run, agent)
    strip, gif = record_episode(agent, seed, n_frames, gif_frames)
    if not math.isnan(logged) and not math.isclose(strip.ret, logged, rel_tol=1e-6, abs_tol=1e-6):
        log.warning("%s: replayed return %.6g differs from eval.csv's %.6g", run, strip.ret, logged)
    title = f"{name or agent.env_id}; test episode seed {seed}: return {strip.ret:.1f} in {strip.length} steps"
    filmstrip(strip, out_pdf, out_png, title)
    size = write_gif(gif, out_gif, fps=fps)
    log.info("%s: %d strip frames, %d GIF frames (%d bytes)", run, len(strip.frames), len(gif.frames), size)
    return strip


def rollout_best(
    summary_csv: str | Path,
    slug: str,
    runs_dir: str | Path,
    out_pdf: str | Path,
    out_png: str | Path,
    out_gif: str | Path,
    n_frames: int = 5,
    gif_frames: int = 60,
    fps: float = 15.0,
) -> Path:
    """Rollout pictures of the best run of one env (by slug, see tree_es.experiments.env_slug)."""
    best = best_runs(summary_csv)
    if slug not in best.index:
        raise KeyError(f"no run of env {slug!r} in {summary_csv}; it has {list(best.index)}")
    row = best.loc[slug]
    run = run_dir(runs_dir, row["experiment"], row["seed"])
    name = f"{row['env_key']}, {row['label']} seed {int(row['seed'])}"
    rollout_run(run, out_pdf, out_png, out_gif, n_frames=n_frames, gif_frames=gif_frames, fps=fps, name=name)
    return run
