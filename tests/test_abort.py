"""Stopping inside a generation: SIGTERM, and the step budget (runners.Control, search._generation)."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tree_es.compiled import TreeLayout
from tree_es.config import TrainConfig
from tree_es.fitness import Aborted, Evaluator, episode_seeds
from tree_es.search import train
from tree_es.tree import Tree


def _layout_and_weights(n: int) -> tuple[TreeLayout, np.ndarray]:
    tree = Tree.complete(0, 3, 1, "linear", np.random.default_rng(0), 0.1)  # Pendulum: 3 inputs, 1 action
    return TreeLayout.of(tree), np.tile(tree.get_weights(), (n, 1))


@pytest.mark.parametrize("workers", [1, 2])
def test_step_limit_aborts_an_evaluation(workers: int) -> None:
    layout, W = _layout_and_weights(4)
    seeds = episode_seeds(0, "train", 1, 2)
    with Evaluator("Pendulum-v1", {}, workers=workers) as ev:
        full = ev.episodes(layout, W, seeds, step_limit=1600)  # 8 episodes x 200 steps: exactly the limit
        assert int(full.lengths.sum()) == 1600
        with pytest.raises(Aborted) as err:
            ev.episodes(layout, W, seeds, step_limit=1599)
        assert err.value.reason == "budget"
        again = ev.episodes(layout, W, seeds)  # the evaluator is usable afterwards, with the same results
        np.testing.assert_array_equal(again.returns, full.returns)


def test_stop_aborts_the_next_step_and_clears() -> None:
    layout, W = _layout_and_weights(2)
    with Evaluator("Pendulum-v1", {}) as ev:
        ev.control.stop()
        with pytest.raises(Aborted) as err:
            ev.episodes(layout, W, episode_seeds(0, "train", 1, 1))
        assert err.value.reason == "signal"
        ev.control.clear()
        assert ev.episodes(layout, W, episode_seeds(0, "train", 1, 1)).lengths.tolist() == [[200], [200]]


def test_no_run_trains_past_its_budget(tmp_path: Path) -> None:
    # Pendulum episodes are 200 steps: a generation of popsize 6 x 2 episodes is 2,400 steps,
    # so a budget of 5,000 ends inside the third generation, which is dropped
    config = TrainConfig(
        env="Pendulum-v1",
        popsize=6,
        episodes=2,
        max_env_steps=5000,
        val_episodes=2,
        test_episodes=2,
        validate_every=1,
        seed=4,
    )
    record = train(config, tmp_path / "run")
    assert record["env_steps"] == 5000
    assert record["generations"] == 2
    assert record["stop_reason"] == "max_env_steps"
    with (tmp_path / "run" / "log.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [int(r["env_steps"]) for r in rows] == [2400, 4800]


ARGS = [
    "--env",
    "Pendulum-v1",
    "--leaf",
    "linear",
    "--popsize",
    "60",
    "--episodes",
    "12",
    "--max-generations",
    "3",
    "--max-env-steps",
    "0",
    "--validate-every",
    "1",
    "--val-episodes",
    "2",
    "--test-episodes",
    "3",
    "--checkpoint-every",
    "100",
    "--seed",
    "5",
    "--quiet",
]


def _train(out: Path) -> subprocess.Popen:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen(
        [sys.executable, "-m", "tree_es.cli", "train", "--out", str(out), *ARGS],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=env,
    )


def _log_rows(path: Path) -> int:
    try:
        return max(0, len(path.read_text().splitlines()) - 1)
    except OSError:
        return 0


def test_sigterm_mid_generation_checkpoints_fast_and_resumes_identically(tmp_path: Path) -> None:
    from test_search import same_run

    ref = tmp_path / "ref"
    assert _train(ref).wait(timeout=300) == 0
    run = tmp_path / "run"
    proc = _train(run)
    deadline = time.time() + 120
    while _log_rows(run / "log.csv") < 1:  # generation 1 is over: the signal lands in generation 2
        assert proc.poll() is None, proc.stderr.read().decode()  # type: ignore[union-attr]
        assert time.time() < deadline
        time.sleep(0.02)
    time.sleep(0.3)
    sent = time.time()
    proc.send_signal(signal.SIGTERM)
    rc = proc.wait(timeout=30)
    took = time.time() - sent
    err = proc.stderr.read().decode()  # type: ignore[union-attr]
    assert rc == 130, err
    # the generation under way is abandoned, not finished: the exit takes less than the
    # reference run's generation 2 did (or 5 s, where a loaded machine makes both slow)
    ref_log = (ref / "log.csv").read_text().splitlines()
    walls = [float(line.split(",")[ref_log[0].split(",").index("wall_s")]) for line in ref_log[1:3]]
    assert took < max(5.0, walls[1] - walls[0]), f"exit took {took:.1f} s, a generation {walls[1] - walls[0]:.1f} s"
    assert "after generation 1" in err, err
    assert _train(run).wait(timeout=300) == 0
    same_run(ref, run)
