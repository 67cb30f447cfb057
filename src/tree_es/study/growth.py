"""How often trees grew, and the growth comparison of an environment (thesis 2.3.3, Algorithm 3).

`growth_counts` counts, per environment and tree label of the study's comparison (role
model rows), the runs whose tree grew at least once; the chapter states it for every
environment. `growth_numbers` is the growth comparison of one environment: one line per
growth variant (rows with role growth) and per main tree row of the same label, with its
growth rule in words (`growth_rule`), growths per run, final nodes, the test IQM with its
bootstrap CI and the env steps spent, validation steps included.
"""

from __future__ import annotations

import math
from typing import Any

import pandas as pd

from . import budget, stats
from .aggregate import TREE_PREFIX, growth_runs, main_runs

COUNT_COLUMNS = ["slug", "env", "env_kwargs", "label", "runs", "grew", "growths"]
NUMBER_COLUMNS = [
    "experiment",
    "label",
    "role",
    "rule",
    "runs",
    "growths_mean",
    "growths_min",
    "growths_max",
    "nodes",
    "iqm",
    "iqm_lo",
    "iqm_hi",
    "steps",
    "same_as",
]


def _num(frame: pd.DataFrame, column: str) -> pd.Series:
    if column not in frame.columns:
        return pd.Series(math.nan, index=frame.index, dtype=float)
    return pd.to_numeric(frame[column], errors="coerce")


def trees(frame: pd.DataFrame) -> pd.DataFrame:
    """The tree runs of a summary."""
    return frame[frame["label"].astype(str).str.startswith(TREE_PREFIX)]


def growth_counts(summary: pd.DataFrame) -> pd.DataFrame:
    """Per environment (slug) and tree label of the comparison: runs, runs that grew, growths in all."""
    frame = trees(main_runs(summary))
    rows = []
    for (slug, label), g in frame.groupby(["slug", "label"], sort=False):
        growths = _num(g, "growths").fillna(0)
        rows.append(
            {
                "slug": slug,
                "env": g["env"].iloc[0],
                "env_kwargs": g["env_kwargs"].iloc[0],
                "label": label,
                "runs": len(g),
                "grew": int((growths > 0).sum()),
                "growths": int(growths.sum()),
            }
        )
    return pd.DataFrame(rows, columns=COUNT_COLUMNS)


def _first(row: pd.Series | dict, key: str, default: Any = None) -> Any:
    value = row.get(key, default)
    return default if value is None or (isinstance(value, float) and math.isnan(value)) else value


def growth_rule(row: pd.Series | dict) -> str:
    """A row's growth rule in words: fixed depth, or how and when it grows and restarts."""
    depth = _first(row, "init_depth", "?")
    depth = int(depth) if isinstance(depth, float) else depth
    mode = str(_first(row, "growth", "?"))
    if mode == "off":
        return f"fixed depth {depth}"
    patience = _first(row, "patience", "?")
    patience = int(patience) if isinstance(patience, float) else patience
    nodes = _first(row, "max_nodes", "?")
    nodes = int(nodes) if isinstance(nodes, float) else nodes
    return (
        f"{mode} from depth {depth}, on {_first(row, 'stagnation', '?')} stagnation, patience {patience}, "
        f"{_first(row, 'growth_restart', '?')} restart, at most {nodes} nodes"
    )


def _roles(frame: pd.DataFrame) -> pd.Series:
    return frame["role"].fillna("model") if "role" in frame.columns else pd.Series("model", index=frame.index)


def comparison_runs(summary: pd.DataFrame, slug: str) -> pd.DataFrame:
    """One env's growth comparison on common seeds: the growth variants, and the main tree rows
    of their labels on the seeds every variant ran (a main row with more seeds is cut to those)."""
    frame = growth_runs(summary, slug)
    roles = _roles(frame)
    variants = frame[roles != "model"]
    if variants.empty:
        return frame
    common = set.intersection(*(set(g["seed"]) for _, g in variants.groupby("experiment")))
    return frame[(roles != "model") | frame["seed"].isin(common)]


def same_runs(frame: pd.DataFrame) -> dict[str, str]:
    """Growth variant -> the main row whose runs it repeats: same label, and on every seed both
    ran the same test score, env steps and generations (a variant whose settings are the main
    row's, trained again)."""
    roles = _roles(frame)
    cols = [c for c in ("test_mean", "env_steps", "generations") if c in frame.columns]
    out = {}
    for variant, v in frame[roles != "model"].groupby("experiment", sort=False):
        for main, m in frame[(roles == "model") & (frame["label"] == v["label"].iloc[0])].groupby("experiment"):
            pairs = v[["seed", *cols]].merge(m[["seed", *cols]], on="seed", suffixes=("_v", "_m"))
            if len(pairs) == len(v) and all((pairs[f"{c}_v"] == pairs[f"{c}_m"]).all() for c in cols):
                out[str(variant)] = str(main)
    return out


def equal_terms(frame: pd.DataFrame) -> tuple[bool, bool]:
    """(every experiment had the same training budget, every experiment ran the same seeds)."""
    budgets = _num(frame, "max_env_steps").dropna().unique()
    seeds = {frozenset(g["seed"]) for _, g in frame.groupby("experiment")}
    return len(budgets) <= 1, len(seeds) <= 1


def short_rule(row: pd.Series | dict) -> str:
    """A row's growth rule as a figure legend names it: fixed depth, or where it starts, what
    stalls it grows on and how CMA-ES restarts (no config keys)."""
    depth = _first(row, "init_depth", "?")
    depth = int(depth) if isinstance(depth, float) else depth
    if str(_first(row, "growth", "?")) == "off":
        return f"fixed depth {depth}"
    signal = {"train": "training", "validation": "validation"}.get(str(_first(row, "stagnation", "")), "?")
    patience = _first(row, "patience", "?")
    patience = int(patience) if isinstance(patience, float) else patience
    restart = str(_first(row, "growth_restart", "?"))
    return f"grows from depth {depth} on {signal} stalls ({patience} gen.), {restart} restarts"


def growth_numbers(
    summary: pd.DataFrame, slug: str, reps: int = 2000, alpha: float = 0.05, seed: int = 0
) -> pd.DataFrame:
    """One env's growth comparison (`comparison_runs`), one line per experiment (main tree rows
    first, as in the table); `same_as` names the main row a variant's runs repeat (`same_runs`)."""
    frame = comparison_runs(summary, slug)
    repeats = same_runs(frame)
    roles = frame["role"].fillna("model") if "role" in frame.columns else pd.Series("model", index=frame.index)
    order = sorted(dict.fromkeys(frame["experiment"]), key=lambda e: roles[frame["experiment"] == e].iloc[0] != "model")
    rows = []
    for experiment in order:
        g = frame[frame["experiment"] == experiment]
        growths = _num(g, "growths").fillna(0)
        scores = _num(g, "test_mean").dropna().to_numpy()
        iqm, lo, hi = (
            stats.stratified_bootstrap_ci(scores, stats.iqm, reps, alpha, seed) if len(scores) else (math.nan,) * 3
        )
        steps = _num(g, budget.STEPS)  # training + validation, as in the results tables
        rows.append(
            {
                "experiment": experiment,
                "label": g["label"].iloc[0],
                "role": roles[g.index[0]],
                "rule": growth_rule(g.iloc[0]),
                "runs": len(g),
                "growths_mean": float(growths.mean()),
                "growths_min": int(growths.min()),
                "growths_max": int(growths.max()),
                "nodes": float(_num(g, "n_nodes").median()),
                "iqm": iqm,
                "iqm_lo": lo,
                "iqm_hi": hi,
                "steps": float(steps.median()),
                "same_as": repeats.get(str(experiment), ""),
            }
        )
    return pd.DataFrame(rows, columns=NUMBER_COLUMNS)


def grew_text(runs: int, grew: int) -> str:
    """'0 of 5 runs grew' (one run: 'the run grew' / 'the run did not grow')."""
    if runs == 1:
        return "the one run grew" if grew else "the one run did not grow"
    return f"{grew} of {runs} runs grew"
