"""What every figure of the results chapter (thesis ch. 3) shares: its inputs and options,
the data helpers (tested with exact values) and the drawing helpers.

A draw function of the registry (tree_es.study.figures.registry) takes a `FigureData`
(results/summary.csv, missing.csv and, read on first use, curves.csv), an env `slug` (None
for a figure over all environments) and the `FigureOptions`, and returns a Figure.
"""

from __future__ import annotations

import dataclasses
import math
import textwrap
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ...config import TrainConfig
from ...experiments import env_display
from .. import stats, style
from ..aggregate import MISSING_COLUMNS, group_column, groups_in_order, main_runs, read_missing
from ..anchors import read_anchors
from ..budget import STEPS, carry_forward


@dataclass(frozen=True)
class FigureOptions:
    """Settings of the figure rules (config figures: and stats:)."""

    grid_points: int = 200  # grid (env steps or seconds) of the learning curves
    reps: int = 2000  # bootstrap resamples of every confidence interval
    alpha: float = 0.05  # 1 - confidence level
    seed: int = 0  # bootstrap seed
    dpi: int = 200  # PNG resolution
    sanity_checks: tuple[str, ...] = ()  # envs (display names) the across-environment figure leaves out

    @classmethod
    def from_mapping(cls, values: dict[str, Any] | None) -> FigureOptions:
        """Options from a rule's params (unknown keys are an error naming them)."""
        values = dict(values or {})
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - names)
        if unknown:
            raise ValueError(f"unknown figure option(s) {unknown}; known: {sorted(names)}")
        if "sanity_checks" in values:
            values["sanity_checks"] = tuple(values["sanity_checks"] or ())
        return cls(**values)


class FigureData:
    """The results/ files a figure reads; curves.csv only when a figure asks for it.

    `summary`, `missing` and `curves` hold the study's comparison (role model rows,
    tree_es.study.aggregate.main_runs); `all_summary` and `all_curves` every row, growth
    variants included, for the growth comparison.
    """

    def __init__(
        self,
        summary: pd.DataFrame,
        missing: pd.DataFrame | None = None,
        curves: pd.DataFrame | str | Path | None = None,
        anchors: Mapping[str, float] | None = None,
    ) -> None:
        self.all_summary = summary
        self.anchors = dict(anchors or {})  # slug -> the random policy's mean return (tree_es.study.anchors)
        self.summary = main_runs(summary)
        missing = missing if missing is not None else pd.DataFrame(columns=MISSING_COLUMNS)
        self.all_missing = missing
        self.missing = main_runs(missing)
        self._curves = curves

    @classmethod
    def read(
        cls,
        summary_csv: str | Path,
        missing_csv: str | Path | None = None,
        curves_csv: str | Path | None = None,
        anchors_csv: str | Path | None = None,
    ) -> FigureData:
        """The files as the pipeline writes them."""
        missing = read_missing(missing_csv) if missing_csv else None
        return cls(pd.read_csv(summary_csv), missing, curves_csv, read_anchors(anchors_csv))

    @cached_property
    def all_curves(self) -> pd.DataFrame:
        """curves.csv (one row per generation of every run)."""
        if self._curves is None:
            raise ValueError("this figure needs results/curves.csv, which was not given")
        return self._curves if isinstance(self._curves, pd.DataFrame) else pd.read_csv(self._curves)

    @cached_property
    def curves(self) -> pd.DataFrame:
        """The generations of the study's comparison (role model runs)."""
        return main_runs(self.all_curves)

    def env(self, slug: str | None) -> pd.DataFrame:
        """The summary rows of one environment."""
        return self.summary[self.summary["slug"] == slug]


CONFIG_COLUMNS = tuple(
    f.name
    for f in dataclasses.fields(TrainConfig)
    if f.name not in ("env", "env_kwargs", "seed", "solve_threshold", "checkpoint_every")
)
"""Config columns of summary.csv that a sweep can vary (see `swept_columns`)."""


# ---- data helpers ---------------------------------------------------------------------------
def step_grid(curves: pd.DataFrame, points: int, x: str = STEPS) -> np.ndarray:
    """`points` values of `x` (curves.csv column: training + validation env steps, or wall_s)
    from 0 to the longest run's last."""
    end = float(pd.to_numeric(curves[x], errors="coerce").max()) if len(curves) else math.nan
    return np.linspace(0.0, end if math.isfinite(end) else 1.0, points)


def run_values(runs: pd.DataFrame, grid: np.ndarray, value: str, x: str = STEPS) -> np.ndarray:
    """Shape (runs, grid): each run's `value` carried forward on the grid of `x`."""
    return np.vstack(
        [
            carry_forward(run[x].to_numpy(), run[value].to_numpy(), grid)
            for _, run in runs.groupby(["experiment", "seed"], sort=True)
        ]
    )


BAND_COLUMNS = ["iqm", "lo", "hi", "n"]
"""Per grid point of `curve_bands`, after the group and the grid column."""


def iqm_band(values: np.ndarray, reps: int = 2000, alpha: float = 0.05, seed: int = 0) -> pd.DataFrame:
    """Per grid point (column): the IQM over the runs that have a value there, with its
    percentile bootstrap CI (tree_es.study.stats.stratified_bootstrap_ci, same seed at
    every point), and n. Columns with equal values share one bootstrap."""
    cache: dict[bytes, tuple[float, float, float]] = {}
    rows = []
    for column in values.T:
        key = column.tobytes()
        if key not in cache:
            cache[key] = stats.stratified_bootstrap_ci(column, stats.iqm, reps, alpha, seed)
        rows.append((*cache[key], int(np.sum(~np.isnan(column)))))
    return pd.DataFrame(rows, columns=BAND_COLUMNS)


def curve_bands(
    curves: pd.DataFrame,
    group: str,
    grid: np.ndarray,
    value: str = "best_so_far",
    reps: int = 2000,
    alpha: float = 0.05,
    seed: int = 0,
    x: str = STEPS,
) -> pd.DataFrame:
    """Per group and grid point of `x` (a column of that name): the IQM over runs with its
    bootstrap band, and n runs."""
    rows = []
    for key, runs in curves.groupby(group, sort=False):
        band = iqm_band(run_values(runs, grid, value, x), reps, alpha, seed)
        rows.append(band.assign(**{group: key, x: grid})[[group, x, *BAND_COLUMNS]])
    return pd.concat(rows, ignore_index=True) if rows else pd.DataFrame(columns=[group, x, *BAND_COLUMNS])


def threshold_of(summary: pd.DataFrame) -> float:
    """The solve threshold of an environment's runs (NaN when it has none)."""
    values = pd.to_numeric(summary.get("solve_threshold", pd.Series(dtype=float)), errors="coerce").dropna()
    return float(values.iloc[0]) if len(values) else math.nan


def swept_columns(summary: pd.DataFrame) -> list[str]:
    """Config columns whose value differs between the experiments of one environment."""
    out = []
    for column in CONFIG_COLUMNS:
        if column in summary.columns:
            per_experiment = summary.groupby("experiment")[column].first()
            if per_experiment.astype(str).nunique() > 1:
                out.append(column)
    return out


def missing_note(missing: pd.DataFrame, slug: str | None = None, expected: int | None = None) -> str | None:
    """A footnote naming the runs of the table that results/ lacks (None when complete)."""
    if missing is None or missing.empty:
        return None
    rows = missing if slug is None else missing[missing["slug"] == slug]
    if rows.empty:
        return None
    names = ", ".join(f"{e}/seed{s}" for e, s in zip(rows["experiment"], rows["seed"]))
    total = f" of {expected}" if expected else ""
    return textwrap.fill(f"Missing {len(rows)}{total} runs (not drawn): {names}.", 110)


# ---- drawing helpers ------------------------------------------------------------------------
def groups(summary: pd.DataFrame) -> tuple[str, list[str], dict[str, str]]:
    """How a figure groups an env's runs: the column (label, or experiment in a sweep), the
    groups in the thesis's order, and their colours."""
    group = group_column(summary)
    keys = groups_in_order(summary, group)
    return group, keys, style.group_colors(keys)


def new_figure(width: float = 6.0, height: float = 3.6, ncols: int = 1, **kw: Any):
    """A figure with one row of `ncols` axes (always a 2-D array of axes)."""
    import matplotlib.pyplot as plt

    return plt.subplots(1, ncols, figsize=(width, height), squeeze=False, **kw)


def legend(fig, ax) -> None:
    """`ax`'s legend under the panels, outside every axes: it never covers a curve, a band or
    the threshold line."""
    handles, labels = ax.get_legend_handles_labels()
    if labels:
        longest = max(len(label) for label in labels)
        ncols = 1 if longest > 45 else 2 if longest > 22 else min(len(labels), 4)  # no wider than the panels
        fig.legend(handles, labels, loc="outside lower center", ncols=ncols, fontsize="small")


def note(fig, text: str | None) -> None:
    """A small grey footnote under the figure (missing runs)."""
    if text:
        fig.text(0.0, 0.0, text, ha="left", va="top", fontsize=7, color="#444444", transform=fig.transFigure)


def empty(ax, text: str) -> None:
    """An axes that says why it is empty."""
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, color="#666666")
    ax.set_xticks([])
    ax.set_yticks([])


STEPS_LABEL = "environment steps (training + validation)"
"""The x label of every figure against env steps: they count validation steps too."""


def steps_axis(ax) -> None:
    """The x axis as training + validation env steps with engineering units (20k, 1.5M)."""
    from matplotlib.ticker import EngFormatter

    ax.xaxis.set_major_formatter(EngFormatter(sep=""))
    ax.set_xlabel(STEPS_LABEL)


WALL_UNITS = ((7200.0, 3600.0, "h"), (120.0, 60.0, "min"), (0.0, 1.0, "s"))
"""(longest run from, seconds per unit, unit) of the wall-clock axis."""


def wall_unit(seconds: float) -> tuple[float, str]:
    """The unit a wall-clock axis reaching `seconds` is drawn in: (seconds per unit, name)."""
    end = seconds if math.isfinite(seconds) else 0.0
    return next((per, name) for start, per, name in WALL_UNITS if end >= start)


def wall_axis(ax, unit: str) -> None:
    """The x axis as wall-clock time of the runs, in `unit` (s, min or h)."""
    ax.set_xlabel(f"wall-clock time ({unit})")


THRESHOLD_REACH = 0.25
"""How far beyond the data (a share of their span) a threshold line may stretch the axis;
farther, it is named in a corner instead, so the axis fits the data."""


def threshold(ax, value: float, horizontal: bool = True) -> None:
    """The solve threshold as a dashed line, when the env has one and lies near the data; a
    threshold far outside the data is named in the axes' corner, not drawn, so the axis spans
    the data (hardcore walker runs in -100 .. 0 against a threshold of 300)."""
    if not math.isfinite(value):
        return
    lim = ax.dataLim
    lo, hi = (lim.y0, lim.y1) if horizontal else (lim.x0, lim.x1)
    span = hi - lo if math.isfinite(hi - lo) and hi > lo else abs(hi) or 1.0
    if lim.height == 0 and lim.width == 0 or (lo - THRESHOLD_REACH * span <= value <= hi + THRESHOLD_REACH * span):
        (ax.axhline if horizontal else ax.axvline)(value, **style.THRESHOLD_STYLE, label="solve threshold")
        return
    where = ("above" if value > hi else "below") if horizontal else ("right of" if value > hi else "left of")
    ax.text(
        0.99,
        0.98,
        f"solve threshold {value:g} ({where} the axis)",
        transform=ax.transAxes,
        ha="right",
        va="top",
        fontsize=7,
        color="#555555",
        gid="threshold-note",
    )


def title(summary: pd.DataFrame, what: str) -> str:
    """'{env}: {what}' for the env of the summary rows."""
    if summary.empty:
        return what
    row = summary.iloc[0]
    return f"{env_display(row['env'], row['env_kwargs'])}: {what}"


def jitter(n: int, width: float = 0.12, seed: int = 0) -> np.ndarray:
    """Horizontal offsets that keep a box's points apart (fixed seed: same picture each time)."""
    return np.random.default_rng(seed).uniform(-width, width, n)


def save(fig, paths: Sequence[str | Path], dpi: int = 200) -> None:
    """Write a figure to each path (PDF, PNG, ...) without timestamps, so reruns are identical."""
    import matplotlib.pyplot as plt

    for path in paths:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        fmt = path.suffix.lstrip(".").lower()
        metadata = {"pdf": {"CreationDate": None, "ModDate": None}, "png": {"Software": None}}.get(fmt)
        fig.savefig(path, dpi=dpi, metadata=metadata)
    plt.close(fig)
