"""What a run's budget bought (thesis ch. 3): validation steps per generation, and whether the
learning curves had flattened when the budget ran out.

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

`late_gains` reads the learning curves (IQM over seeds of the incumbent's validation score,
runs carried forward on the steps of the longest run) over the last fifth of those steps and
the fifth before, and says whether each curve was still rising.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from . import stats

STEPS = "train_val_env_steps"
"""curves.csv and summary.csv: training plus validation env steps (the budget figures' x)."""
VAL_STEPS = "val_env_steps"
"""curves.csv: validation env steps by the end of each generation (summary.csv: the run's total)."""
STEPS_TO_SOLVE = "train_val_steps_to_solve"
"""summary.csv: training plus validation env steps until the incumbent first reached the threshold."""
WALL = "wall_s"
"""log.csv: the run's wall-clock seconds at the end of each generation (validation included)."""
CANDIDATES_PER_VALIDATION = 2  # search._generation validates the generation's best and CMA-ES's mean
FLAT_SHARE = 0.05
"""A curve had flattened when its last fifth added less than this share of its whole rise."""
PARTS = 5
"""`late_gains` compares the last 1/PARTS of the steps with the 1/PARTS before it (the
chapter's prose, tree_es.study.paper.prose.curves_at_end, says "fifth")."""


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


LATE_COLUMNS = ["runs", "start", "before", "late", "end", "gain", "gain_before", "rising"]


def late_gains(
    curves: pd.DataFrame,
    group: str,
    value: str = "incumbent_val",
    x: str = STEPS,
    parts: int = PARTS,
    flat_share: float = FLAT_SHARE,
) -> pd.DataFrame:
    """Per group (rows in order of first appearance): whether its curve was still rising.

    The curve is the IQM over the group's runs of `value`, each run carried forward on `x`
    (as the learning curves draw it), read at the end of the longest run of the frame (`end`),
    1/`parts` of that before (`late`) and 2/`parts` before (`before`); `start` is the IQM of
    the runs' first values. `gain` = end - late (the last fifth), `gain_before` = late -
    before. `rising`: the last fifth added more than nothing and at least `flat_share` of the
    curve's whole rise (end - start); a curve that did not rise over the budget is rising if
    its last fifth gained at all.
    """
    columns = [group, *LATE_COLUMNS]
    top = float(pd.to_numeric(curves[x], errors="coerce").max()) if len(curves) else math.nan
    if math.isnan(top):  # no runs, or none that records its validation steps
        return pd.DataFrame(columns=columns)
    points = np.array([(parts - 2) / parts, (parts - 1) / parts, 1.0]) * top
    rows = []
    for key, frame in curves.groupby(group, sort=False):
        held, first = [], []
        for _, run in frame.groupby(["experiment", "seed"], sort=True):
            run = run.sort_values(x, kind="stable")
            held.append(carry_forward(run[x].to_numpy(), run[value].to_numpy(), points))
            first.append(float(pd.to_numeric(run[value], errors="coerce").iloc[0]))
        before, late, end = (stats.iqm(column) for column in np.vstack(held).T)
        start = stats.iqm(first)
        gain, rise = end - late, end - start
        rising = bool(gain > 0 and (rise <= 0 or gain >= flat_share * rise))
        rows.append([key, len(held), start, before, late, end, gain, late - before, rising])
    return pd.DataFrame(rows, columns=columns)
