"""tree_es.study.rollout: filmstrip and GIF of one test episode, from a stand-in and a trained agent."""

from __future__ import annotations

import os
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pandas as pd
import pytest

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

from tree_es.study import rollout  # noqa: E402


class PushLeft:
    """Stand-in agent: always action 0, so CartPole falls over within a few dozen steps."""

    env_id = "CartPole-v1"
    env_kwargs: dict = {}
    wrappers: tuple = ()

    def act(self, obs: np.ndarray) -> int:
        return 0


def test_record_episode_keeps_only_the_frames_asked_for():
    strip, gif = rollout.record_episode(PushLeft(), seed=3, n_frames=4, gif_frames=6)
    assert strip.steps[0] == 0 and strip.steps[-1] == strip.length
    assert len(strip.frames) == 4 and len(gif.frames) == 6
    assert strip.frames[0].shape == (400, 600, 3) and strip.frames[0].dtype == np.uint8
    assert strip.ret == strip.length  # CartPole pays 1 per step
    again, _ = rollout.record_episode(PushLeft(), seed=3, n_frames=4, gif_frames=6)
    assert again.length == strip.length and np.array_equal(again.frames[-1], strip.frames[-1])


def test_filmstrip_and_gif_from_a_stand_in_agent(tmp_path):
    strip, gif = rollout.record_episode(PushLeft(), seed=0, n_frames=5, gif_frames=20)
    rollout.filmstrip(strip, tmp_path / "r.pdf", tmp_path / "r.png", title="CartPole-v1")
    size = rollout.write_gif(gif, tmp_path / "r.gif", fps=10)
    assert (tmp_path / "r.pdf").read_bytes()[:4] == b"%PDF"
    png = iio.imread(tmp_path / "r.png")
    assert png.shape[1] > 2 * png.shape[0]  # a strip: much wider than tall
    frames = iio.imread(tmp_path / "r.gif", index=None)
    # Pillow merges identical consecutive frames into one longer frame.
    assert 2 <= frames.shape[0] <= len(gif.frames) and frames.shape[1:3] == (200, 300)
    assert 0 < size == (tmp_path / "r.gif").stat().st_size < rollout.GIF_MAX_BYTES


def test_gif_shrinks_to_fit(tmp_path):
    strip, gif = rollout.record_episode(PushLeft(), seed=0, n_frames=2, gif_frames=40)
    size = rollout.write_gif(gif, tmp_path / "r.gif", max_bytes=20_000)
    frames = iio.imread(tmp_path / "r.gif", index=None)
    assert size <= 20_000 and frames.shape[0] < len(gif.frames)


@pytest.fixture(scope="module")
def trained_run(tmp_path_factory) -> Path:
    """A real run folder: two generations of CartPole-v1, then the run's test episodes."""
    from tree_es.config import TrainConfig
    from tree_es.search import train

    runs = tmp_path_factory.mktemp("runs")
    config = TrainConfig(
        env="CartPole-v1",
        popsize=4,
        episodes=1,
        max_generations=2,
        max_env_steps=0,
        validate_every=1,
        val_episodes=2,
        test_episodes=2,
    )
    train(config, runs / "cp_tree" / "seed0")
    return runs


def test_rollout_of_a_trained_run_replays_its_first_test_episode(trained_run, tmp_path):
    run = trained_run / "cp_tree" / "seed0"
    strip = rollout.rollout_run(run, tmp_path / "r.pdf", tmp_path / "r.png", tmp_path / "r.gif")
    first = pd.read_csv(run / "eval.csv").iloc[0]
    assert strip.seed == int(first["seed"])
    assert strip.ret == pytest.approx(float(first["return"]))
    assert strip.length == int(first["length"])
    for name in ("r.pdf", "r.png", "r.gif"):
        assert (tmp_path / name).stat().st_size > 0


def test_rollout_best_picks_the_highest_test_mean(trained_run, tmp_path):
    summary = pd.DataFrame(
        [
            {
                "experiment": "cp_other",
                "env": "CartPole-v1",
                "env_kwargs": "{}",
                "label": "mlp",
                "seed": 0,
                "test_mean": 10.0,
                "solved": False,
                "env_steps": 1,
                "wall_s": 1.0,
            },
            {
                "experiment": "cp_tree",
                "env": "CartPole-v1",
                "env_kwargs": "{}",
                "label": "tree/linear",
                "seed": 0,
                "test_mean": 20.0,
                "solved": False,
                "env_steps": 1,
                "wall_s": 1.0,
            },
        ]
    )
    summary.to_csv(tmp_path / "summary.csv", index=False)
    best = rollout.best_runs(tmp_path / "summary.csv")
    assert list(best.index) == ["CartPole-v1"] and best.loc["CartPole-v1", "experiment"] == "cp_tree"
    out = [tmp_path / f"rollout_CartPole-v1.{ext}" for ext in ("pdf", "png", "gif")]
    run = rollout.rollout_best(tmp_path / "summary.csv", "CartPole-v1", trained_run, *out)
    assert run == trained_run / "cp_tree" / "seed0"
    assert all(p.stat().st_size > 0 for p in out)
    with pytest.raises(KeyError, match="LunarLander-v3"):
        rollout.rollout_best(tmp_path / "summary.csv", "LunarLander-v3", trained_run, *out)


def test_readout_writes_the_shown_trees_rules_and_its_animation(trained_run, tmp_path):
    from tree_es.study import interpret, readout

    summary = pd.DataFrame(
        [
            {
                "experiment": "cp_tree",
                "env": "CartPole-v1",
                "env_kwargs": "{}",
                "label": "tree/linear",
                "seed": 0,
                "test_mean": 20.0,
                "solved": False,
                "env_steps": 1,
                "wall_s": 1.0,
            },
        ]
    )
    summary.to_csv(tmp_path / "summary.csv", index=False)
    tex = readout.write_rules(
        tmp_path / "summary.csv", "CartPole-v1", trained_run, tmp_path / "rules.tex", n_episodes=2
    ).read_text()
    rules = interpret.rules_of_run(trained_run / "cp_tree" / "seed0")
    body = tex.split(r"\endlastfoot", 1)[1].split(r"\end{longtable}", 1)[0].strip().splitlines()
    # a leaf's first row carries its number and share; further rows continue its conditions and actions
    heads = [line for line in body if not line.startswith(" &") and not line.startswith("&")]
    assert len(heads) == len(rules)  # one leaf per leaf used, none cut off
    for line, r in zip(heads, rules.itertuples()):
        cells = [c.strip() for c in line.removesuffix(r"\\").split("&")]
        assert cells[0] == str(r.leaf) and cells[3] == f"{100 * r.share:.1f}\\%"
    assert not any("..." in line for line in body)
    assert r"\label{tab:rules-CartPole-v1}" in tex and "cp\\_tree seed 0" in tex
    made = readout.animate_shown(tmp_path / "summary.csv", "CartPole-v1", trained_run, tmp_path / "a.gif", max_frames=4)
    assert (tmp_path / "a.gif").stat().st_size > 0 and 2 <= len(made.steps) <= 4


def test_pendulum_pictures_start_hanging_down(tmp_path):
    class Swing:
        env_id, env_kwargs, wrappers = "Pendulum-v1", {}, ()

    # seeds 0-9 start away from hanging down (within 0.3 rad of pi), seed 10 starts there
    pd.DataFrame({"episode": [0, 1, 2], "seed": [0, 10, 34], "return": [-1.0, -2.0, -3.0]}).to_csv(
        tmp_path / "eval.csv", index=False
    )
    assert rollout.shown_episode(tmp_path, Swing()) == (10, -2.0)
    assert rollout.shown_episode(tmp_path, PushLeft()) == (0, -1.0)  # elsewhere: the first episode
