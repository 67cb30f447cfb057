"""What the results chapter (thesis ch. 3) reads: the summary, environment facts, this machine.

`load_summary` reads results/summary.csv and adds the keys the chapter groups by (display
name, macro part, slug); `env_facts` reads an environment's spaces through the same
`tree_es.policy.make_env` the runs use; `hardware_info` and `software_versions` describe
the machine and packages of the pipeline.
"""

from __future__ import annotations

import json
import math
import os
import platform
import re
from collections.abc import Iterable
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ...experiments import env_display, env_slug
from ...provenance import setup_summary, versions
from ...records import read_run_record
from .. import style
from ..aggregate import TREE_PREFIX
from ..latex import MISSING, env_macro, isnan, label_macro, parse_kwargs

REQUIRED = ("experiment", "env", "label", "seed", "test_mean", "solved", "env_steps", "wall_s")


def as_bool(x: Any) -> bool:
    """A summary.csv cell as a bool: True/true/1/yes, or a true number."""
    if isinstance(x, str):
        return x.strip().lower() in ("true", "1", "yes")
    return bool(x) and not isnan(x)


def load_summary(path: str | Path | pd.DataFrame) -> pd.DataFrame:
    """Read summary.csv and add env_key (display name), env_id (macro part), label_id, slug."""
    frame = path.copy() if isinstance(path, pd.DataFrame) else pd.read_csv(path)
    missing = [c for c in REQUIRED if c not in frame.columns]
    if missing:
        raise KeyError(f"summary has no column(s) {missing}; it has {list(frame.columns)}")
    if "env_kwargs" not in frame.columns:
        frame["env_kwargs"] = ""
    frame["env_kwargs"] = frame["env_kwargs"].fillna("").astype(str)
    frame["solved"] = frame["solved"].map(as_bool)
    frame["env_key"] = [env_display(e, k) for e, k in zip(frame["env"], frame["env_kwargs"])]
    frame["env_id"] = [env_macro(e, k) for e, k in zip(frame["env"], frame["env_kwargs"])]
    frame["slug"] = [env_slug(e, k) for e, k in zip(frame["env"], frame["env_kwargs"])]
    frame["label_id"] = frame["label"].map(label_macro)
    clash = frame.groupby("env_id")["env_key"].nunique()
    if (clash > 1).any():
        raise ValueError(f"environments map to the same macro name: {list(clash[clash > 1].index)}")
    return frame


def envs_in_order(frame: pd.DataFrame) -> list[str]:
    """Environment keys in the order they first appear in the summary."""
    return list(dict.fromkeys(frame["env_key"]))


def labels_in_order(labels: Iterable[str]) -> list[str]:
    """Labels in the thesis's order (tree_es.study.style.LABEL_ORDER), unknown ones last."""
    return style.labels_in_order(labels)


def median(x: pd.Series) -> float:
    """Median of the numbers in a column, NaN when it has none."""
    x = pd.to_numeric(x, errors="coerce").dropna()
    return float(x.median()) if len(x) else math.nan


def numeric(x: pd.Series) -> pd.Series:
    """A column as numbers (NaN where a cell is not one)."""
    return pd.to_numeric(x, errors="coerce")


def tree_runs(frame: pd.DataFrame) -> pd.DataFrame:
    """The tree runs of a summary (labels tree/...)."""
    return frame[frame["label"].str.startswith(TREE_PREFIX)]


def column(group: pd.DataFrame, name: str) -> pd.Series:
    """A column of the summary, or NaNs when the summary has no such column."""
    return group[name] if name in group.columns else pd.Series([math.nan] * len(group), dtype=float)


def single_leaf(group: pd.DataFrame) -> np.ndarray:
    """Which runs ended as a single leaf, a tree that never split (`n_nodes` 1), per row."""
    return (pd.to_numeric(column(group, "n_nodes"), errors="coerce") == 1).to_numpy()


# -- environment facts ---------------------------------------------------------------------


@dataclass(frozen=True)
class EnvFacts:
    """What the setup section says about an environment's spaces."""

    action: str  # "discrete" or "continuous" (or "unknown" if it cannot be made)
    n_obs: int | None
    n_act: int | None


def env_facts(env: str, env_kwargs: Any = None) -> EnvFacts:
    """Observation and action dimensions of an environment, made as the runs make it."""
    try:
        import gymnasium as gym

        from ...policy import make_env

        e = make_env(env, parse_kwargs(env_kwargs))
        try:
            obs, act = e.observation_space, e.action_space
        finally:
            e.close()
    except Exception:  # an env this machine cannot build: the prose says less
        return EnvFacts("unknown", None, None)
    n_obs = int(np.prod(obs.shape)) if obs.shape else None
    if isinstance(act, gym.spaces.Discrete):
        return EnvFacts("discrete", n_obs, int(act.n))
    return EnvFacts("continuous", n_obs, int(np.prod(act.shape or ())))


# -- hardware and software -----------------------------------------------------------------


def _proc_line(path: str, prefix: str) -> str | None:
    """The value after ':' of the first line of a /proc file starting with `prefix`."""
    try:
        for line in Path(path).read_text().splitlines():
            if line.lower().startswith(prefix.lower()):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return None


def hardware_info() -> dict[str, str]:
    """Cores, CPU model, memory and OS of this machine (the one that ran the pipeline)."""
    model = _proc_line("/proc/cpuinfo", "model name") or platform.processor() or platform.machine()
    mem = _proc_line("/proc/meminfo", "MemTotal")
    return {
        "cores": str(os.cpu_count() or MISSING),
        "cpu": re.sub(r"\s+", " ", model),
        "memory_gib": f"{int(mem.split()[0]) / 2**20:.0f}" if mem else MISSING,
        "os": f"{platform.system()} {platform.release()}",
    }


def runs_setup(frame: pd.DataFrame) -> tuple[dict[str, str], dict[str, str]] | None:
    """Hardware and software of the machines the summary's runs trained on, from their
    run.json files (`provenance.setup_summary`); None when no run records a machine."""
    paths = frame["path"].dropna() if "path" in frame.columns else pd.Series(dtype=str)
    records = []
    for folder in paths:
        record = read_run_record(Path(str(folder)))
        if record is not None:
            records.append(record)
    setup = setup_summary(records)
    if not setup["machines"]:
        return None
    main, others = setup["machines"][0], setup["machines"][1:]
    extra = ""
    if others:
        names = ", ".join(f"{o['cpu']} ({o['runs']})" for o in others)
        extra = f" on {main['runs']} of {setup['runs']} runs; the others on {names}"
    hardware = {
        "cores": str(main["cores"]),
        "cpu": f"{main['cpu']}{extra}",
        "memory_gib": f"{float(main['memory_gib']):.0f}" if main.get("memory_gib") else MISSING,
        "os": str(main.get("os") or MISSING),
    }
    software = {name: ", ".join(v) for name, v in setup["versions"].items()}
    software["snakemake"] = software_versions()["snakemake"]
    return hardware, {name: software.get(name, MISSING) for name in SOFTWARE}


SOFTWARE = ("python", "numpy", "gymnasium", "cma", "snakemake", "tree-es")
"""Packages the setup section names (macro ``\\Version`` + name)."""


def software_versions() -> dict[str, str]:
    """Versions of the packages the runs depend on (tree_es.provenance.versions) and Snakemake."""
    out = {k: v for k, v in versions().items() if v != "not installed"}
    try:
        out["snakemake"] = metadata.version("snakemake")
    except metadata.PackageNotFoundError:
        pass
    return {name: out.get(name, MISSING) for name in SOFTWARE}
