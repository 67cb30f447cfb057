"""What a run's budget bought (thesis ch. 3): validation steps per generation, and the
carried-forward values the learning curves draw.

A run's budget (`max_env_steps`) limits its training steps; validating the candidates on the
fixed validation episodes costs steps on top. log.csv records the training steps of each
generation, run.json only the run's validation total (`val_env_steps`), so
`validation_steps` places that total on the generations: it is spread over the validations
the log shows (tree_es.search: a generation with a `val_score` scored two candidates, the best
of the generation and CMA-ES's mean, on the validation episodes; a growth by visit counts
played them once more for one candidate; a run whose last generation was dropped for the
budget validated the mean once after its last row), each candidate's share the same. The sum
is exact; each generation's part is exact when every validation episode has the same length
(Pendulum's 200 steps), else an even share of the episodes' mean length.

Whether the curves had flattened is tree_es.study.flatness (it needs the statistics, which
the aggregate rule, a user of this module, does not).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

STEPS = "train_val_env_steps"
"""curves.csv and summary.csv: training plus validation env steps (the budget figures' x)."""
VAL_STEPS = "val_env_steps"
"""curves.csv: validation env steps by the end of each generation (summary.csv: the run's total)."""
STEPS_TO_SOLVE = "train_val_steps_to_solve"
"""summary.csv: training plus validation env steps until the incumbent first reached the threshold."""
WALL = "wall_s"
"""log.csv: the run's wall-clock seconds at the end of each generation (validation included)."""
CANDIDATES_PER_VALIDATION = 2  # search._generation validates the generation's best and CMA-ES's mean


def _true(column: pd.Series) -> np.ndarray:
    """A log.csv column of booleans (written true/false) as a bool array."""
    return column.astype(str).str.strip().str.lower().isin(("true", "1", "1.0")).to_numpy()


def validation_units(log: pd.DataFrame, visits: bool) -> np.ndarray:
    """Per logged generation, the candidates it scored on the validation episodes: 2 when it
    validated (`val_score` set), plus 1 when it grew by visit counts (`visits`: growth visits)."""
    validated = pd.to_numeric(log["val_score"], errors="coerce").notna().to_numpy()
    units = CANDIDATES_PER_VALIDATION * validated.astype(float)
    if visits:
        units = units + _true(log["grew"])
    return units


def validation_steps(log: pd.DataFrame, total: float, visits: bool = False, dropped: bool = False) -> np.ndarray:
    """Cumulative validation env steps at the end of each logged generation: the run's `total`
    (run.json `val_env_steps`) spread over its validations by candidates scored (module doc).

    `dropped`: the run's last generation was dropped for the budget, and CMA-ES's mean was
    validated once more after the last row (run.json `env_steps` above the last row's).
    NaN when the run records no total.
    """
    units = validation_units(log, visits)
    whole = float(units.sum()) + (1.0 if dropped else 0.0)
    if total is None or math.isnan(float(total)):
        return np.full(len(log), math.nan)
    if whole == 0:
        return np.zeros(len(log))
    return float(total) * np.cumsum(units) / whole


def validation_steps_to_solve(
    log: pd.DataFrame,
    total: float,
    steps_to_solve: float,
    generation_solved: float | None,
    visits: bool = False,
    dropped: bool = False,
) -> float:
    """Validation env steps spent until the incumbent first reached the threshold (NaN if never).

    The solve is the validation of generation `generation_solved` (run.json; without it, the
    first generation whose training steps reached `steps_to_solve`): the validations before it
    and its own two candidates count, not a growth after it. A solve at training steps beyond
    that row's is the validation after a dropped last generation: the whole total.
    """
    if steps_to_solve is None or math.isnan(float(steps_to_solve)):
        return math.nan
    if total is None or math.isnan(float(total)):
        return math.nan
    steps = pd.to_numeric(log["env_steps"], errors="coerce").to_numpy()
    if generation_solved is not None and not math.isnan(float(generation_solved)):
        rows = np.flatnonzero(pd.to_numeric(log["generation"], errors="coerce").to_numpy() == float(generation_solved))
    else:
        rows = np.flatnonzero(steps >= float(steps_to_solve))
    if len(rows) == 0 or float(steps_to_solve) > steps[rows[0]]:
        return float(total)
    i = int(rows[0])
    units = validation_units(log, visits)
    whole = float(units.sum()) + (1.0 if dropped else 0.0)
    validated = CANDIDATES_PER_VALIDATION if pd.notna(pd.to_numeric(log["val_score"], errors="coerce").iloc[i]) else 0
    return float(total) * (float(units[:i].sum()) + validated) / whole if whole else 0.0


def carry_forward(x: np.ndarray, y: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """A run's value at each grid point: the last y recorded at x <= grid (NaN before x[0]).

    Points with no x (NaN) are left out; a run with none is NaN everywhere."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    keep = ~np.isnan(x)
    x, y = x[keep], y[keep]
    grid = np.asarray(grid, dtype=float)
    if x.size == 0:
        return np.full(grid.shape, np.nan)
    order = np.argsort(x, kind="stable")
    x, y = x[order], y[order]
    idx = np.searchsorted(x, grid, side="right") - 1
    return np.where(idx >= 0, y[np.clip(idx, 0, None)], np.nan)
