"""Whether the learning curves had flattened when the budget ran out (thesis ch. 3).

`late_gains` reads the learning curves (IQM over seeds of the incumbent's validation score,
runs carried forward on the steps of the longest run) over the last fifth of those steps and
the fifth before, and says whether each curve was still rising.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from . import stats
from .budget import STEPS, carry_forward

FLAT_SHARE = 0.05
"""A curve had flattened when its last fifth added less than this share of its whole rise."""
PARTS = 5
"""`late_gains` compares the last 1/PARTS of the steps with the 1/PARTS before it (the
chapter's prose, tree_es.study.paper.growth_prose.curves_at_end, says "fifth")."""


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
