"""tree_es.study.aggregate and tree_es.experiments on synthetic run folders: exact values.

`write_fake_run` writes a run folder with the documented files and columns (through the
real writers of tree_es.records); test_figures, test_tables and test_workflow use it too.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from tree_es.config import TrainConfig
from tree_es.experiments import env_slug
from tree_es.records import record_digest
from tree_es.study.aggregate import aggregate, missing_message, read_missing, write_aggregates

ROOT = Path(__file__).resolve().parents[1]
SCHEMA = ROOT / "workflow" / "schemas" / "experiments.schema.yaml"
CONFIG_SCHEMA = ROOT / "workflow" / "schemas" / "config.schema.yaml"


def write_fake_run(
    folder: Path,
    *,
    env: str = "CartPole-v1",
    env_kwargs: dict | None = None,
    model: str = "tree",
    leaf: str = "linear",
    seed: int = 0,
    steps=(100, 200, 300),
    best=(10.0, 30.0, 20.0),
    nodes=(1, 1, 3),
    test=(500.0, 480.0),
    threshold: float = 475.0,
    steps_to_solve: int | None = None,
    wall_to_solve: float | None = None,
    wall_s: float = 2.5,
    validated: tuple[bool, ...] | None = None,
    val_steps: int = 40,
    generation_solved: int | None = None,
    outcomes: dict | None = None,
    **config_kw,
) -> dict:
    """A run folder as tree_es.search.train writes it, with the given numbers; returns run.json.

    `validated`: the generations that validated (default the first and the last, as a run
    that ends on its budget does), each costing `val_steps` validation env steps.
    """
    from tree_es.modelfile import model_record
    from tree_es.models import build_model
    from tree_es.policy import Adapter, make_env
    from tree_es.records import LOG_COLUMNS, csv_text, json_text, write_run_folder

    config = TrainConfig(env=env, env_kwargs=env_kwargs or {}, model=model, leaf=leaf, seed=seed, **config_kw)
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    best_so_far = np.maximum.accumulate(np.asarray(best, dtype=float))
    validated = validated if validated is not None else tuple(i in (0, len(steps) - 1) for i in range(len(steps)))
    rows = []
    for i, (s, b, bs, n) in enumerate(zip(steps, best, best_so_far, nodes)):
        rows.append(
            {
                "generation": i + 1,
                "evaluations": 10 * (i + 1),
                "env_steps": s,
                "wall_s": 0.1 * (i + 1),
                "best": b,
                "mean": b / 2,
                "std": 1.0,
                "best_so_far": bs,
                "val_score": bs if validated[i] else None,
                "incumbent_val": bs,
                "sigma": 0.5,
                "n_nodes": n,
                "depth": int(math.log2(n + 1)) - 1,
                "n_weights": 10 * n,
                "grew": i > 0 and n != nodes[i - 1],
                "restarted": False,
                "nonfinite": 0,
            }
        )
    eval_text = csv_text(
        ["episode", "seed", "return", "length"],
        [{"episode": i, "seed": 1000 + i, "return": r, "length": 500} for i, r in enumerate(test)],
    )
    env_obj = make_env(env, env_kwargs or {})
    adapter = Adapter.for_env(env_obj, env, leaf)
    env_obj.close()
    depth = int(math.log2(nodes[-1] + 1)) - 1 if model == "tree" else 0
    built = build_model(
        model, adapter.n_inputs, adapter.n_outputs, np.random.default_rng(seed), leaf=leaf, init_depth=depth
    )
    visits = [7] * built.n_nodes if model != "mlp" else None
    tree_text = json_text(model_record(built, env, env_kwargs or {}, adapter, visits))
    record = {
        "config": config.to_dict(),
        "seed": seed,
        "label": config.label,
        "versions": {"python": "3"},
        "git_commit": "abc123",
        "workers": 1,
        "generations": len(steps),
        "env_steps": steps[-1],
        "val_env_steps": val_steps * sum(validated),
        "wall_s": wall_s,
        "test_mean": float(np.mean(test)),
        "test_std": float(np.std(test)),
        "test_median": float(np.median(test)),
        "solve_threshold": threshold,
        "solved": bool(np.mean(test) >= threshold),
        "steps_to_solve": steps_to_solve,
        "wall_to_solve": wall_to_solve,
        "generation_solved": generation_solved,
        "n_nodes": built.n_nodes,
        "n_nodes_pruned": max(built.n_nodes - 2, 1),
        "depth": built.depth,
        "n_weights": built.n_weights,
        "growths": sum(r["grew"] for r in rows),
        "restarts": 0,
        "nonfinite": 0,
        "stop_reason": "max_env_steps",
        **({"test_outcomes": outcomes} if outcomes is not None else {}),
    }
    files = {"log.csv": csv_text(LOG_COLUMNS, rows), "tree.json": tree_text, "eval.csv": eval_text}
    return write_run_folder(folder, files, record)


def _expected(root: Path, *runs: tuple[str, int]) -> list[dict]:
    return [
        {"experiment": e, "seed": s, "path": str(root / e / f"seed{s}"), "slug": "CartPole-v1", "label": "tree/linear"}
        for e, s in runs
    ]


@pytest.fixture
def two_runs(tmp_path: Path) -> tuple[Path, list[dict]]:
    write_fake_run(tmp_path / "a" / "seed0", seed=0, test=(500.0, 480.0), steps_to_solve=200, wall_to_solve=1.5)
    write_fake_run(tmp_path / "a" / "seed1", seed=1, test=(100.0, 300.0), best=(5.0, 6.0, 7.0))
    return tmp_path, _expected(tmp_path, ("a", 0), ("a", 1), ("a", 2))


def test_summary_has_one_row_per_run_with_exact_results(two_runs):
    root, expected = two_runs
    summary, curves, missing = aggregate(expected)
    assert list(summary["seed"]) == [0, 1]
    first, second = summary.iloc[0], summary.iloc[1]
    assert first["experiment"] == "a" and first["label"] == "tree/linear" and first["slug"] == "CartPole-v1"
    assert first["env_kwargs"] == "{}" and first["model"] == "tree" and first["leaf"] == "linear"
    assert first["test_mean"] == 490.0 and first["test_std"] == 10.0
    assert bool(first["solved"]) is True and bool(second["solved"]) is False
    assert first["steps_to_solve"] == 200 and first["wall_to_solve"] == 1.5
    assert math.isnan(second["steps_to_solve"]) and math.isnan(second["wall_to_solve"])
    assert second["test_mean"] == 200.0 and second["test_std"] == 100.0
    assert first["env_steps"] == 300 and first["generations"] == 3 and first["wall_s"] == 2.5
    assert first["n_nodes"] == 3 and first["n_nodes_pruned"] == 1 and first["n_weights"] > 0
    assert first["solve_threshold"] == 475.0 and first["growths"] == 1
    assert first["hidden"] == "16" and first["path"] == str(root / "a" / "seed0")


def test_a_walkers_test_outcomes_become_one_column_each(tmp_path):
    write_fake_run(tmp_path / "w" / "seed0", outcomes={"fall": 3, "finish": 90, "walk": 5, "stand": 2})
    write_fake_run(tmp_path / "w" / "seed1")  # an env whose episodes are not watched
    summary, _, _ = aggregate(_expected(tmp_path, ("w", 0), ("w", 1)))
    first, second = summary.iloc[0], summary.iloc[1]
    assert [first[f"test_{k}"] for k in ("fall", "finish", "walk", "stand")] == [3, 90, 5, 2]
    assert all(math.isnan(second[f"test_{k}"]) for k in ("fall", "finish", "walk", "stand"))
    assert "test_outcomes" not in summary.columns


def test_curves_hold_every_generation_with_run_columns(two_runs):
    _, expected = two_runs
    _, curves, _ = aggregate(expected)
    assert list(curves.columns[:5]) == ["experiment", "env", "slug", "label", "seed"]
    assert len(curves) == 6
    run0 = curves[curves["seed"] == 0]
    assert list(run0["env_steps"]) == [100, 200, 300]
    assert list(run0["best_so_far"]) == [10.0, 30.0, 30.0]
    assert list(run0["grew"]) == [False, False, True]


def test_missing_runs_are_listed_with_their_reason(two_runs, tmp_path):
    root, expected = two_runs
    (root / "a" / "seed2").mkdir(parents=True)
    (root / "a" / "seed2" / "log.csv").write_text("generation\n")
    expected.append({"experiment": "b", "seed": 0, "path": str(root / "b" / "seed0")})
    write_fake_run(root / "c" / "seed0")
    (root / "c" / "seed0" / "run.json").write_text("{ truncated")
    expected.append({"experiment": "c", "seed": 0, "path": str(root / "c" / "seed0")})
    summary, _, missing = aggregate(expected)
    assert len(summary) == 2
    assert list(missing["experiment"]) == ["a", "b", "c"]
    reasons = list(missing["reason"])
    assert reasons[0] == "incomplete: no tree.json, eval.csv, run.json"
    assert reasons[1] == "no run folder"
    assert reasons[2].startswith(f"{root / 'c' / 'seed0' / 'run.json'}: not valid JSON")
    assert missing_message(missing, 5) == (
        "3 of 5 runs are missing (a/seed2, b/seed0, c/seed0); see results/missing.csv"
    )
    assert missing_message(missing.iloc[0:0], 5) is None


def test_write_aggregates_round_trips(two_runs, tmp_path):
    _, expected = two_runs
    out = tmp_path / "results"
    summary, curves, missing = write_aggregates(expected, out / "summary.csv", out / "curves.csv", out / "missing.csv")
    back = pd.read_csv(out / "summary.csv")
    assert list(back.columns) == list(summary.columns)
    assert back["test_mean"].tolist() == [490.0, 200.0]
    assert len(pd.read_csv(out / "curves.csv")) == 6
    assert read_missing(out / "missing.csv")[["experiment", "seed"]].values.tolist() == [["a", 2]]
    assert read_missing(tmp_path / "nowhere.csv").empty


def test_no_runs_gives_empty_frames_with_columns(tmp_path):
    summary, curves, missing = aggregate(_expected(tmp_path, ("a", 0)))
    assert summary.empty and "test_mean" in summary.columns
    assert curves.empty and len(missing) == 1


def test_a_run_json_without_its_label_is_named_in_missing(tmp_path):
    record = write_fake_run(tmp_path / "r", seed=0)
    del record["label"]
    record["digest"] = record_digest(record)
    (tmp_path / "r" / "run.json").write_text(json.dumps(record))
    summary, _, missing = aggregate([{"experiment": "e", "seed": 0, "path": str(tmp_path / "r")}])
    assert summary.empty and missing["reason"].tolist() == ["run.json has no label"]


def test_env_slug_names_keyword_arguments():
    from tree_es.study.paper import data as paper

    assert env_slug("LunarLander-v3") == "LunarLander-v3"
    assert env_slug("BipedalWalker-v3", {"hardcore": True}) == "BipedalWalker-v3_hardcore-true"
    assert env_slug("BipedalWalker-v3", '{"hardcore": true}') == "BipedalWalker-v3_hardcore-true"
    for env, kw in (("LunarLander-v3", {"continuous": True, "gravity": -5.0}), ("CartPole-v1", {})):
        assert env_slug(env, kw) == paper.env_slug(env, kw)  # the chapter finds figures by it
