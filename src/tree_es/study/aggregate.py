"""Aggregation of run folders into the tidy tables that figures and tables read (thesis ch. 3).

`aggregate` reads the run folders (log.csv, eval.csv, tree.json, run.json; see
docs/architecture.md) that an experiments table expects and returns three frames:

- summary: one row per run, with its identity (experiment, env, env_kwargs, slug, label,
  seed), every config field of its run.json, and its results (test score, solved, steps and
  wall time to the first solve, final size, ...), with its steps as training, validation and
  both (`env_steps`, `val_env_steps`, `train_val_env_steps`; to the first solve
  `steps_to_solve`, training only, and `train_val_steps_to_solve`);
- curves: every generation of every run (log.csv) with the run's identity columns, and the
  validation steps spent by its end (`val_env_steps`) with the training plus validation total
  (`train_val_env_steps`, the budget figures' x; tree_es.study.budget derives both);
- missing: the expected runs without a complete, readable run folder, and why: a folder whose
  digests do not check (`tree_es.records.read_run_record`: run.json's own, and those of the
  files it lists) is named there and never reported; the same folder expected twice is an error.

Figures and tables read only these files, never the run folders. They group runs by model
label, or by experiment where several experiments of an environment share a label (a sweep):
`group_column` decides, `groups_in_order` orders. `best_run` is the one rule by which the
tree figure, the chapter's text and the rollout pictures pick an environment's best run.

Every run carries its row's `role` (tree_es.experiments): `model` rows make the study's
comparison (figures, results, verdicts, the across-environment reading, the best run);
`growth` rows are growth variants of an env's tree row, read only by its growth comparison
(`main_runs` and `growth_runs` split them).
"""

from __future__ import annotations

import io
import json
import math
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import pandas as pd

from ..experiments import env_slug
from ..records import LISTED_FILES, read_run_record
from ..safeio import RUN_FILE_BYTES, ReadError, read_bytes
from ..tree import TreeFormatError
from . import budget, style

RUN_FILES = ("log.csv", "tree.json", "eval.csv", "run.json")
ID_COLUMNS = ["experiment", "env", "env_kwargs", "slug", "label", "seed", "role"]
RESULT_COLUMNS = [
    "test_mean",
    "test_std",
    "test_median",
    "solve_threshold",
    "solved",
    "steps_to_solve",
    budget.STEPS_TO_SOLVE,
    "wall_to_solve",
    "env_steps",
    "val_env_steps",
    budget.STEPS,
    "generations",
    "wall_s",
    "n_nodes",
    "n_nodes_pruned",
    "depth",
    "n_weights",
    "growths",
    "restarts",
    "nonfinite",
    "stop_reason",
    "workers",
    "git_commit",
]
"""run.json results in the order summary.csv shows them (the two train_val columns derived,
`with_validation_steps`); other scalar keys follow."""
SKIP_KEYS = {"config", "versions", "seed", "label"}
OUTCOMES = ("fall", "finish", "walk", "stand")  # run.json's test_outcomes (tree_es.finish.walker_outcomes)
MISSING_COLUMNS = ["experiment", "seed", "slug", "label", "path", "reason", "role"]
MAIN_ROLE, GROWTH_ROLE = "model", "growth"


class RunError(ValueError):
    """A run folder is missing, incomplete or unreadable; the message says which file."""


def _cell(value: Any) -> Any:
    """A run.json value as one CSV cell: lists joined by commas, dicts as JSON, None as NaN."""
    if value is None:
        return math.nan
    if isinstance(value, (list, tuple)):
        return ",".join(map(str, value))
    if isinstance(value, dict):
        return json.dumps(value, sort_keys=True)
    return value


def read_run(folder: str | Path, experiment: str, role: str = MAIN_ROLE) -> tuple[dict[str, Any], pd.DataFrame]:
    """A run folder as its summary row and its log; raises RunError naming the problem."""
    folder = Path(folder)
    absent = [name for name in RUN_FILES if not (folder / name).is_file()]
    if len(absent) == len(RUN_FILES):
        raise RunError("no run folder" if not folder.exists() else "empty run folder")
    if absent:
        raise RunError(f"incomplete: no {', '.join(absent)}")
    try:
        record = read_run_record(folder, LISTED_FILES) or {}
        log = pd.read_csv(io.BytesIO(read_bytes(folder / "log.csv", RUN_FILE_BYTES, "log.csv", follow=False)))
    except (TreeFormatError, ReadError) as err:
        raise RunError(str(err)) from None
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as err:
        raise RunError(f"unreadable log.csv: {err}") from None
    try:
        return _summary_row(folder, experiment, role, record, log)
    except RunError:
        raise
    except (KeyError, TypeError, ValueError, AttributeError) as err:
        raise RunError(f"run.json or log.csv is malformed ({type(err).__name__}: {err})") from None


def _summary_row(
    folder: Path, experiment: str, role: str, record: dict[str, Any], log: pd.DataFrame
) -> tuple[dict[str, Any], pd.DataFrame]:
    config = record.get("config")
    if not isinstance(config, dict) or "env" not in config:
        raise RunError("run.json has no config")
    if not record.get("label"):
        raise RunError("run.json has no label")
    env_kwargs = config.get("env_kwargs") or {}
    seed: Any = record.get("seed", config.get("seed", 0))
    row: dict[str, Any] = {
        "experiment": experiment,
        "env": config["env"],
        "env_kwargs": json.dumps(env_kwargs, sort_keys=True),
        "slug": env_slug(config["env"], env_kwargs),
        "label": record["label"],
        "seed": int(seed),
        "role": role,
    }
    for key, value in config.items():
        if key not in row and key not in ("seed", "solve_threshold"):
            row[key] = _cell(value)
    results = {k: v for k, v in record.items() if k not in SKIP_KEYS and not isinstance(v, dict)}
    for key in RESULT_COLUMNS:
        row[key] = _cell(results.pop(key, None))
    for key, value in results.items():
        row[key] = _cell(value)
    outcomes = record.get("test_outcomes")
    if isinstance(outcomes, dict):  # a walker's test episodes: test_fall, test_finish, test_walk, test_stand
        for kind in OUTCOMES:
            row[f"test_{kind}"] = _cell(outcomes.get(kind))
    row["path"] = folder.as_posix()
    return with_validation_steps(row, log, config, record)


def _number(value: Any) -> float:
    try:
        return math.nan if value is None else float(value)
    except (TypeError, ValueError):
        return math.nan


def with_validation_steps(
    row: dict[str, Any], log: pd.DataFrame, config: Mapping[str, Any], record: Mapping[str, Any]
) -> tuple[dict[str, Any], pd.DataFrame]:
    """The summary row and the log with the validation steps placed (tree_es.study.budget):
    per generation `val_env_steps` (cumulative) and `train_val_env_steps` in the log, the
    run's `train_val_env_steps` and `train_val_steps_to_solve` in the row. NaN where run.json
    records no validation total."""
    total = _number(record.get("val_env_steps"))
    train = _number(record.get("env_steps"))
    visits = config.get("growth") == "visits"
    last = float(pd.to_numeric(log["env_steps"], errors="coerce").iloc[-1]) if len(log) else 0.0
    dropped = bool(train > last)  # the generation that would pass the budget was dropped (search._out_of_budget)
    val = budget.validation_steps(log, total, visits, dropped)
    log = log.assign(**{budget.VAL_STEPS: val, budget.STEPS: pd.to_numeric(log["env_steps"], errors="coerce") + val})
    solve_val = budget.validation_steps_to_solve(
        log, total, _number(record.get("steps_to_solve")), _number(record.get("generation_solved")), visits, dropped
    )
    row = {
        **row,
        budget.STEPS: train + total,
        budget.STEPS_TO_SOLVE: _number(record.get("steps_to_solve")) + solve_val,
    }
    return row, log


def aggregate(expected: Iterable[Mapping[str, Any]]) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    """(summary, curves, missing) over the expected runs.

    Each expected run is a mapping with `experiment`, `seed` and `path` (its run folder), and
    optionally `slug` and `label` (used in missing.csv when the run has no readable run.json)
    and `role` (the row's role, default model).
    """
    expected = list(expected)
    seen: dict[str, str] = {}
    for run in expected:
        where = os.path.realpath(run["path"])
        if where in seen:
            raise RunError(f"{run['path']}: the same run folder as {seen[where]}, given twice; give each run once")
        seen[where] = str(run["path"])
    rows, logs, missing = [], [], []
    for run in expected:
        try:
            row, log = read_run(run["path"], run["experiment"], run.get("role", MAIN_ROLE))
        except RunError as err:
            missing.append(
                {
                    "experiment": run["experiment"],
                    "seed": int(run["seed"]),
                    "slug": run.get("slug", ""),
                    "label": run.get("label", ""),
                    "path": Path(run["path"]).as_posix(),
                    "reason": str(err),
                    "role": run.get("role", MAIN_ROLE),
                }
            )
            continue
        rows.append(row)
        ids = {k: row[k] for k in ("experiment", "env", "slug", "label", "seed", "role")}
        logs.append(log.assign(**ids)[[*ids, *log.columns]])
    summary = pd.DataFrame(rows)
    if summary.empty:
        summary = pd.DataFrame(columns=[*ID_COLUMNS, *RESULT_COLUMNS, "path"])
    else:
        summary = summary[[c for c in summary.columns if c != "path"] + ["path"]]
        summary["solved"] = summary["solved"].astype(bool)
    curves = (
        pd.concat(logs, ignore_index=True)
        if logs
        else pd.DataFrame(columns=["experiment", "env", "slug", "label", "seed", "role"])
    )
    return summary, curves, pd.DataFrame(missing, columns=MISSING_COLUMNS)


def write_aggregates(
    expected: Iterable[Mapping[str, Any]],
    summary_csv: str | Path,
    curves_csv: str | Path,
    missing_csv: str | Path,
) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    """`aggregate` the expected runs and write summary.csv, curves.csv and missing.csv."""
    summary, curves, missing = aggregate(expected)
    for frame, path in ((summary, summary_csv), (curves, curves_csv), (missing, missing_csv)):
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        frame.to_csv(path, index=False)
    return summary, curves, missing


def missing_message(missing: pd.DataFrame, total: int) -> str | None:
    """One warning line about missing runs, or None when every run is there."""
    if missing.empty:
        return None
    runs = ", ".join(f"{e}/seed{s}" for e, s in zip(missing["experiment"], missing["seed"]))
    return f"{len(missing)} of {total} runs are missing ({runs}); see results/missing.csv"


def read_missing(path: str | Path) -> pd.DataFrame:
    """missing.csv as a frame (empty when the file is absent)."""
    path = Path(path)
    if not path.exists() or path.stat().st_size == 0:
        return pd.DataFrame(columns=MISSING_COLUMNS)
    return pd.read_csv(path)


def _roles(frame: pd.DataFrame) -> pd.Series:
    if "role" not in frame.columns:
        return pd.Series(MAIN_ROLE, index=frame.index)
    return frame["role"].fillna(MAIN_ROLE).astype(str)


def main_runs(frame: pd.DataFrame) -> pd.DataFrame:
    """The rows of the study's comparison (role model; all rows of a frame without roles)."""
    return frame[_roles(frame) == MAIN_ROLE]


def growth_runs(frame: pd.DataFrame, slug: str) -> pd.DataFrame:
    """One env's growth comparison: its growth variants and the main tree rows of their labels."""
    env = frame[frame["slug"] == slug]
    variants = env[_roles(env) == GROWTH_ROLE]
    main = main_runs(env)
    return env[
        env.index.isin(variants.index) | (env.index.isin(main.index) & env["label"].isin(set(variants["label"])))
    ]


def group_column(summary: pd.DataFrame) -> str:
    """`label`, or `experiment` when several experiments of an env share a label (a sweep)."""
    if summary.empty:
        return "label"
    per_label = summary.groupby(["slug", "label"])["experiment"].nunique()
    return "experiment" if (per_label > 1).any() else "label"


def groups_in_order(summary: pd.DataFrame, group: str) -> list[str]:
    """Groups of a figure in the thesis's label order (experiments: in table order)."""
    if group == "label":
        return style.labels_in_order(summary["label"])
    return list(dict.fromkeys(summary["experiment"]))


TREE_PREFIX = "tree/"
"""Labels of tree models start with this (tree/constant, tree/linear, tree/perceptron)."""


def best_run(summary: pd.DataFrame, slug: str | None = None, trees_only: bool = False) -> pd.Series | None:
    """The run with the highest test score (of one env `slug`; of tree models only if asked).

    Ties (CartPole's capped 500s are common) go to the experiment that comes first in the
    summary (the experiments table's order), then to the lowest seed. This is the one rule:
    the tree figure, the chapter's macros and the rollout pictures all call it.
    """
    summary = main_runs(summary)
    frame = summary if slug is None else summary[summary["slug"] == slug]
    if trees_only:
        frame = frame[frame["label"].astype(str).str.startswith(TREE_PREFIX)]
    frame = frame.assign(_score=pd.to_numeric(frame["test_mean"], errors="coerce")).dropna(subset=["_score"])
    if frame.empty:
        return None
    order = {e: i for i, e in enumerate(dict.fromkeys(summary["experiment"]))}
    frame = frame.assign(_order=frame["experiment"].map(order), _seed=frame["seed"].astype(int))
    frame = frame.sort_values(["_score", "_order", "_seed"], ascending=[False, True, True], kind="stable")
    return frame.iloc[0].drop(["_score", "_order", "_seed"])


def shown_run(summary: pd.DataFrame, slug: str) -> pd.Series | None:
    """The run the tree figure and the rollout show: the best tree run, else the best run."""
    run = best_run(summary, slug, trees_only=True)
    return run if run is not None else best_run(summary, slug)
