"""The walker study's results ship with the project (issue 11.5): they re-evaluate exactly."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from tree_es.fitness import Evaluator
from tree_es.modelfile import load_model

ROOT = Path(__file__).resolve().parents[1]
RUN = ROOT / "results" / "runs" / "walker_tree_linear" / "seed100"

pytestmark = pytest.mark.skipif(not (RUN / "run.json").exists(), reason="the shipped walker results are not here")


def _replay(n: int | None = None) -> tuple[dict, list[dict], np.ndarray]:
    record = json.loads((RUN / "run.json").read_text())
    with (RUN / "eval.csv").open() as f:
        rows = list(csv.DictReader(f))[:n]
    model, meta = load_model(RUN / "tree.json")
    assert meta["env"] == "BipedalWalker-v3" and record["test_backend"] == "gymnasium"
    seeds = np.array([int(r["seed"]) for r in rows])
    with Evaluator(meta["env"], meta.get("env_kwargs") or {}, obs_scaling=meta.get("obs_scaling", "none")) as ev:
        ep = ev.episodes(model.layout(), model.get_weights()[None, :], seeds)
    return record, rows, ep.returns[0]


def test_a_shipped_walker_tree_replays_its_test_episodes() -> None:
    _, rows, returns = _replay(3)
    assert returns.tolist() == [float(r["return"]) for r in rows]


@pytest.mark.slow
def test_a_shipped_walker_tree_gets_its_recorded_test_mean() -> None:
    record, rows, returns = _replay()
    assert len(rows) == record["config"]["test_episodes"] == 100
    assert float(np.mean(returns)) == record["test_mean"]


def test_the_readme_table_of_shipped_walker_runs_is_what_they_hold(monkeypatch: pytest.MonkeyPatch) -> None:
    """docs/walker.md's table is tools/walker_table.py's output for the shipped runs, row for row."""
    monkeypatch.chdir(ROOT)
    monkeypatch.syspath_prepend(str(ROOT / "tools"))
    import walker_table

    want = walker_table.rows(["config/walker.tsv", "config/growth_walker.tsv"])
    readme = (ROOT / "docs" / "walker.md").read_text().splitlines()
    start = readme.index(want[0])
    assert readme[start : start + len(want)] == want
