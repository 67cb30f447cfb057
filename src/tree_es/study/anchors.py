"""The fixed anchors of the across-environment aggregate (thesis ch. 3, "Across environments").

A run's test score is put on its environment's scale with two anchors that no run can move:
0 is the mean return of a uniformly random policy, measured here, and 1 the solve threshold
(Agarwal et al. 2021, sec. 4: human- or random-normalised scores). `random_returns` plays a
random policy on an environment made as the runs make it (tree_es.policy.make_env), every
action drawn from the action space seeded once, every episode reset with its own seed;
`write_random_policy` does so for each environment of the study and writes the CSV the
aggregate reads (results/random_policy.csv, rule random_policy).
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

RANDOM_EPISODES = 20
"""Episodes of the random policy per environment."""

RANDOM_SEED = 0
"""Seed of the first episode (the others follow) and of the action space."""

COLUMNS = ["slug", "env", "env_kwargs", "episodes", "seed", "random_mean", "random_std"]


def random_returns(
    env: str,
    env_kwargs: Mapping[str, Any] | None = None,
    episodes: int = RANDOM_EPISODES,
    seed: int = RANDOM_SEED,
    wrappers: Sequence[str] = (),
) -> np.ndarray:
    """Returns of `episodes` episodes of a uniformly random policy (seeds seed, seed + 1, ...)."""
    from ..policy import make_env

    e = make_env(env, dict(env_kwargs or {}), wrappers=wrappers)
    try:
        e.action_space.seed(seed)
        out = np.zeros(episodes)
        for i in range(episodes):
            e.reset(seed=seed + i)
            done = False
            while not done:
                _, reward, terminated, truncated, _ = e.step(e.action_space.sample())
                out[i] += float(reward)
                done = terminated or truncated
        return out
    finally:
        e.close()


def measure(
    envs: Iterable[tuple[str, str, Mapping[str, Any] | None]],
    episodes: int = RANDOM_EPISODES,
    seed: int = RANDOM_SEED,
) -> pd.DataFrame:
    """One row per (slug, env id, env kwargs): the random policy's mean and standard deviation."""
    rows = []
    for slug, env, kwargs in envs:
        x = random_returns(env, kwargs, episodes, seed)
        rows.append(
            {
                "slug": slug,
                "env": env,
                "env_kwargs": json.dumps(dict(kwargs or {}), sort_keys=True),
                "episodes": episodes,
                "seed": seed,
                "random_mean": float(x.mean()),
                "random_std": float(x.std(ddof=1)) if episodes > 1 else 0.0,
            }
        )
    return pd.DataFrame(rows, columns=COLUMNS)


def write_random_policy(
    envs: Iterable[tuple[str, str, Mapping[str, Any] | None]],
    out_csv: str | Path,
    episodes: int = RANDOM_EPISODES,
    seed: int = RANDOM_SEED,
) -> pd.DataFrame:
    """Measure the random policy on each environment and write results/random_policy.csv."""
    table = measure(envs, episodes, seed)
    out = Path(out_csv)
    out.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(out, index=False)
    return table


def read_anchors(path: str | Path | None) -> dict[str, float]:
    """Slug -> the random policy's mean return, from results/random_policy.csv (none: empty)."""
    if path is None or not Path(path).exists():
        return {}
    table = pd.read_csv(path)
    return {str(s): float(x) for s, x in zip(table["slug"], table["random_mean"])}
