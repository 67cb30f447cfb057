"""The setup section's words (thesis ch. 3): the settings the reported runs used, their
seeds, stop rule and time, each a clause that tree_es.study.paper.numbers stores as a macro.

A setting is named in words, never by its config key; a value that varies over the runs is
written as a range or as a list with the environments that use each.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import pandas as pd

from ...config import specs
from ..latex import MISSING, fmt_int, fmt_seeds, fmt_steps, join, tex_escape, textsf, texttt
from .data import as_bool, column, labels_in_order


STAGNATION_PHRASES = {
    "train": "the best training score",
    "validation": "the validation score on the fixed validation episodes",
}
RESTART_PHRASES = {
    "cold": "CMA-ES restarts from the grown weight vector with a fresh covariance and the initial step size",
    "warm": "CMA-ES continues from the grown weight vector with the step size and covariance "
    "it had learned, the copied nodes inheriting those of the leaf they copy",
}
def time_spent(total: str, median: str, longest: str, worker_time: str | None) -> str:
    """The runs' time as a clause: wall time summed over runs, and worker time only where some
    run used more than one worker (wall time times workers; no CPU time is recorded)."""
    text = f"{total} of wall time summed over runs (a median of {median} per run, the longest {longest})"
    if worker_time is not None:
        text += f", or {worker_time} of worker time (each run's wall time times its workers)"
    return text


def seeds_by_row(frame: pd.DataFrame) -> str:
    """The seeds each experiment ran, grouped by environment: one range per env when its rows
    agree, else one per experiment (no range is stated for rows that did not run it)."""
    parts = []
    for env, group in frame.groupby("env_key", sort=False):
        sets = {str(x): fmt_seeds(g["seed"]) for x, g in group.groupby("experiment", sort=False)}
        if len(set(sets.values())) == 1:
            parts.append(f"{next(iter(sets.values()))} on {texttt(env)}")
        else:
            parts.append(join([f"{seeds} in {texttt(x)}" for x, seeds in sets.items()]) + f" on {texttt(env)}")
    return "; ".join(parts)


def stop_rule(frame: pd.DataFrame) -> str:
    """How runs stopped besides the budget: on solving (validation), in all, some or no runs."""
    on = frame["stop_on_solve"].map(as_bool) if "stop_on_solve" in frame.columns else pd.Series([True] * len(frame))
    solve = "as soon as its incumbent reached the solve threshold on the validation episodes"
    if on.all():
        return solve + ", or else"
    if on.any():
        return f"(in the experiments set to stop on solving) {solve}, or else"
    return ""


def _disjoint(sets: Sequence[set]) -> bool:
    return all(not (a & b) for i, a in enumerate(sets) for b in sets[i + 1 :])


def choice_phrase(frame: pd.DataFrame, name: str, phrases: Mapping[str, str], default: str) -> str:
    """The phrase of a config choice in force; when runs differ, each phrase with the
    environments whose runs use it (in words, never the config's key)."""
    values = frame[name].fillna(default).astype(str) if name in frame.columns and len(frame) else None
    if values is None or values.nunique() <= 1:
        value = values.iloc[0] if values is not None else default
        return phrases.get(value, tex_escape(value))
    where = frame["env_key"] if "env_key" in frame.columns else frame["env"]
    # name the smallest set that tells the values apart: environments, else model labels, else both
    envs = {v: set(where[values == v]) for v in dict.fromkeys(values)}
    labels = {v: set(frame.loc[values == v, "label"]) for v in envs} if "label" in frame.columns else {}
    parts = []
    for value in envs:
        if _disjoint(list(envs.values())):
            said = "on " + join([texttt(x) for x in sorted(envs[value])])
        elif labels and _disjoint(list(labels.values())):
            said = "for " + join([textsf(x) for x in labels_in_order(labels[value])])
        else:
            pairs = frame.loc[values == value, ["label", "env_key" if "env_key" in frame.columns else "env"]]
            said = join([f"{textsf(a)} on {texttt(b)}" for a, b in dict.fromkeys(map(tuple, pairs.to_numpy()))])
        parts.append(f"{phrases.get(value, tex_escape(value))} ({said})")
    return ", or ".join(parts)


OBS_PHRASES = {
    "none": "as the environment returns them, unscaled",
    "bounds": r"scaled by the finite bounds of the observation space to \([-1, 1]\) (unbounded dimensions unchanged)",
    "running": "standardized by the running mean and standard deviation of the training observations, "
    "folded into the saved weights",
}
"""How observations reach the models, per value of the config's obs_scaling."""


def obs_scaling_sentence(frame: pd.DataFrame) -> str:
    """How observations reach the models, as a sentence: one phrase when every run agrees,
    else each phrase with the environments whose runs use it (never an empty list)."""
    column_ = frame["obs_scaling"].fillna("none").astype(str) if "obs_scaling" in frame.columns else None
    if column_ is None or column_.nunique() <= 1:
        value = column_.iloc[0] if column_ is not None and len(column_) else "none"
        return f"Observations reach the models {OBS_PHRASES.get(value, tex_escape(value))}."
    parts = []
    for value in dict.fromkeys(column_):
        envs = frame.loc[column_ == value, "env_key"] if "env_key" in frame.columns else frame.loc[column_ == value, "env"]
        parts.append(f"{OBS_PHRASES.get(value, tex_escape(value))} on {join([texttt(x) for x in dict.fromkeys(envs)])}")
    return "Observations reach the models " + "; ".join(parts) + "."


def config_phrase(frame: pd.DataFrame, name: str, kind: str) -> str:
    """A config column over all runs: its value if one, "a to b" if numbers vary, else a list.

    Special values (popsize 0: pycma's default) are named in words, apart from the range of
    the others: "pycma's default (...) or 40".
    """
    if name not in frame.columns or frame[name].dropna().empty:
        return MISSING
    values = frame[name].dropna()
    if kind == "text":
        return join([tex_escape(v) for v in dict.fromkeys(values.astype(str))])
    x = pd.to_numeric(values, errors="coerce").dropna()
    if x.empty:
        return MISSING
    special = {v: sp.prose for v, sp in specs()[name].special.items() if sp.prose} if name in specs() else {}
    words = [special[v] for v in sorted(special) if (x == v).any()]  # the words its field gives them
    x = x[~x.isin(list(special))]

    def one(v: float) -> str:
        if kind == "steps":
            return fmt_steps(v)
        return fmt_int(v) if kind == "int" else f"{v:g}".replace("-", r"\ensuremath{-}")

    if len(x):
        lo, hi = float(x.min()), float(x.max())
        words.append(one(lo) if lo == hi else f"{one(lo)} to {one(hi)}")
    return " or ".join(words)
