"""Figures over generations (thesis ch. 3): learning curves, tree growth (thesis 2.3.3) and
the growth comparison of an env's growth variants.

All read curves.csv: each run's rows carried forward on a common grid, so a run that stopped
early (solved, or out of budget) keeps its last value to the grid's end. The grid is of env
steps, training plus validation (tree_es.study.budget.STEPS), or for `learning_curves_wall`
of the runs' wall-clock seconds.
"""

from __future__ import annotations

from typing import Any

import pandas as pd

from .. import style
from ..budget import STEPS, WALL
from .common import (
    FigureData,
    FigureOptions,
    curve_bands,
    empty,
    groups,
    legend,
    missing_note,
    new_figure,
    note,
    run_values,
    step_grid,
    steps_axis,
    threshold,
    threshold_of,
    title,
    wall_axis,
    wall_unit,
)

CURVE_PANELS = (
    ("best_so_far", "best training return so far", "training (optimistic)"),
    ("incumbent_val", "incumbent's validation return", "validation (fixed episodes)"),
)
"""The two panels of `learning_curves`: curves.csv column, y label and panel title."""


def learning_curves(data: FigureData, slug: str | None, options: FigureOptions):
    """Against env steps (training + validation), the IQM over seeds with its bootstrap
    confidence band and the threshold: the best training return so far (the optimizer's view:
    the best of a generation's means over a few episodes, optimistic) and the incumbent's mean
    return on the fixed validation episodes (what the run would return if it stopped there)."""
    return _learning_curves(data, slug, options, STEPS)


def learning_curves_wall(data: FigureData, slug: str | None, options: FigureOptions):
    """`learning_curves` against the runs' wall-clock time (log.csv wall_s) instead of env steps."""
    return _learning_curves(data, slug, options, WALL)


def _learning_curves(data: FigureData, slug: str | None, options: FigureOptions, x: str):
    s, c = data.env(slug), data.curves[data.curves["slug"] == slug]
    group, keys, _ = groups(s)
    styles = style.group_styles(keys)
    fig, axes = new_figure(width=10.0, ncols=2, sharey=True)
    if c.empty:
        for ax in axes[0]:
            empty(ax, "no runs yet")
    else:
        grid = step_grid(c, options.grid_points, x)
        per, unit = wall_unit(grid[-1]) if x == WALL else (1.0, "")
        for ax, (value, ylabel, _) in zip(axes[0], CURVE_PANELS):
            bands = curve_bands(c, group, grid, value, options.reps, options.alpha, options.seed, x)
            for key in keys:
                b = bands[bands[group] == key]
                n = int(s[s[group] == key].shape[0])
                ax.plot(b[x] / per, b["iqm"], **styles[key].line(), label=f"{key} (n={n})", gid=f"curve:{key}")
                ax.fill_between(b[x] / per, b["lo"], b["hi"], color=styles[key].color, alpha=0.2, linewidth=0)
            threshold(ax, threshold_of(s))
            if x == WALL:
                wall_axis(ax, unit)
            else:
                steps_axis(ax)
            ax.set_ylabel(ylabel)
            ax.yaxis.set_tick_params(labelleft=True)
        legend(fig, axes[0, 1])
    for ax, (_, _, panel) in zip(axes[0], CURVE_PANELS):
        ax.set_title(panel)
    level = f"{100 * (1 - options.alpha):.0f}%"
    against = "against wall-clock time, " if x == WALL else ""
    fig.suptitle(title(s, f"learning curves ({against}IQM, {level} bootstrap CI)"), fontweight="bold")
    note(fig, missing_note(data.missing, slug))
    return fig


def size_during_generations(curves: pd.DataFrame, x: str = STEPS) -> pd.DataFrame:
    """Curves with each generation's tree size placed at the env steps (column `x`) where it started.

    log.csv records a generation at its end, before a growth decided then; the tree a
    generation evaluated held from the previous row's env steps (0 for the first) to its own.
    """
    if curves.empty:
        return curves
    start = curves.groupby(["experiment", "seed"], sort=False)[x].shift(1).fillna(0)
    return curves.assign(**{x: start})


def tree_growth(data: FigureData, slug: str | None, options: FigureOptions):
    """Tree size against env steps (training + validation): each run thin, the median per
    group bold, growths ticked."""
    s = data.env(slug)
    s = s[s["label"].astype(str).str.startswith("tree/")]
    c = data.curves[(data.curves["slug"] == slug) & data.curves["label"].astype(str).str.startswith("tree/")]
    group, keys, _ = groups(s)
    fig = _sizes(s, c, group, keys, style.group_styles(keys), options, "tree size (| = growth)")
    note(fig, missing_note(data.missing, slug))
    return fig


def growth_variants(data: FigureData, slug: str | None, options: FigureOptions):
    """The growth comparison of one env (tree_es.study.growth.comparison_runs): tree size
    against env steps per experiment, its growth variants beside the main tree row, each named
    by its growth rule in words and drawn in its model's colour."""
    from ..growth import comparison_runs, short_rule

    s = comparison_runs(data.all_summary, str(slug))
    c = data.all_curves
    c = c[c["slug"] == slug]
    c = c[c["experiment"].isin(set(s["experiment"]))]
    c = c.merge(s[["experiment", "seed"]], on=["experiment", "seed"])  # the comparison's seeds only
    keys = list(dict.fromkeys(s["experiment"]))
    first = {k: s[s["experiment"] == k].iloc[0] for k in keys}
    roles = {k: str(first[k].get("role", "model")) if "role" in s else "model" for k in keys}
    names = {k: short_rule(first[k]) + (" (main)" if roles[k] == "model" else "") for k in keys}
    styles = style.variant_styles(keys, [str(first[k]["label"]) for k in keys])
    fig = _sizes(s, c, "experiment", keys, styles, options, "growth rules (| = growth)", names)
    note(fig, missing_note(data.all_missing[data.all_missing["experiment"].isin(keys)], slug))
    return fig


def _sizes(
    s: pd.DataFrame,
    c: pd.DataFrame,
    group: str,
    keys: list[str],
    styles: dict[str, style.GroupStyle],
    options: FigureOptions,
    what: str,
    names: dict[str, str] | None = None,
):
    """Nodes against env steps: each run a thin step line ticked where it grew, the median per
    group bold in the group's style (line style and markers too, for experiments), named by
    `names` (default: the group's key); each node limit a dotted line in its groups' colour."""
    names = names or {k: str(k) for k in keys}
    c = size_during_generations(c)
    fig, axes = new_figure()
    ax = axes[0, 0]
    if c.empty:
        empty(ax, "no tree runs yet")
    else:
        _run_sizes(ax, c, group, styles)
        grid = step_grid(c, options.grid_points)
        for key in keys:
            if not (c[group] == key).any():
                continue
            sizes = pd.DataFrame(run_values(c[c[group] == key], grid, "n_nodes"))
            ax.step(
                grid,
                sizes.median(axis=0),
                where="post",
                **styles[key].line(),
                linewidth=2,
                label=f"{names[key]}, median",
                gid=f"median:{key}",
            )
        caps = node_limits(s, group, keys)
        _node_limit_lines(ax, caps, styles, names)
        steps_axis(ax)
        ax.set_ylabel("nodes")
        ax.set_ylim(0, max([*caps, float(pd.to_numeric(c["n_nodes"], errors="coerce").max())]) * 1.08)
        legend(fig, ax)
    ax.set_title(title(s, what))
    return fig


def _run_sizes(ax: Any, c: pd.DataFrame, group: str, styles: dict[str, style.GroupStyle]) -> None:
    """Each run's size as a thin step line in its group's colour, ticked (|) where it grew."""
    for (key, _, _), run in c.groupby([group, "experiment", "seed"], sort=True):
        ax.step(run[STEPS], run["n_nodes"], where="post", color=styles[key].color, alpha=0.45, linewidth=0.9)
        grown = run[run["n_nodes"].diff() > 0]
        ax.plot(
            grown[STEPS],
            grown["n_nodes"],
            "|",
            color=styles[key].color,
            markersize=10,
            markeredgewidth=1.5,
            alpha=0.8,
        )


def _node_limit_lines(
    ax: Any, caps: dict[float, list[str]], styles: dict[str, style.GroupStyle], names: dict[str, str]
) -> None:
    """Each node limit a dotted line: grey when all groups share it, else in its first group's colour."""
    for cap, owners in caps.items():
        shared = len(caps) == 1
        ax.axhline(
            cap,
            color="#999999" if shared else styles[owners[0]].color,
            linestyle=":",
            linewidth=1,
            label=f"node limit {cap:g}" if shared else f"node limit {cap:g} ({', '.join(names[k] for k in owners)})",
            gid=f"node-limit:{cap:g}",
        )


def node_limits(s: pd.DataFrame, group: str, keys: list[str]) -> dict[float, list[str]]:
    """Each node limit (max_nodes) of the runs drawn, with the groups whose runs have it."""
    if "max_nodes" not in s.columns:
        return {}
    out: dict[float, list[str]] = {}
    for key in keys:
        for cap in pd.to_numeric(s.loc[s[group] == key, "max_nodes"], errors="coerce").dropna().unique():
            out.setdefault(float(cap), []).append(key)
    return out
