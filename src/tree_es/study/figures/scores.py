"""Figures of the final test scores (thesis ch. 3): per-seed points and boxes, the
interquartile mean with its bootstrap CI, the probability of improvement of trees over the
baselines (tree_es.study.stats), and hyperparameter sweeps.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from .. import stats, style
from .common import (
    FigureData,
    FigureOptions,
    empty,
    groups,
    jitter,
    missing_note,
    new_figure,
    note,
    swept_columns,
    threshold,
    threshold_of,
    title,
)

MIN_BOX = 5
"""Fewest runs a box is drawn for: quartiles of fewer points say less than the points themselves."""


def score_boxes(data: FigureData, slug: str | None, options: FigureOptions):
    """Final test score per label: each seed a point, the IQM a diamond, and a box over the
    seeds where there are at least `MIN_BOX`."""
    s = data.env(slug).dropna(subset=["test_mean"])
    group, keys, colors = groups(s)
    fig, axes = new_figure(width=max(4.0, 1.1 * len(keys) + 1.5))
    ax = axes[0, 0]
    if s.empty:
        empty(ax, "no runs yet")
    else:
        values = [s[s[group] == k]["test_mean"].to_numpy(float) for k in keys]
        boxed = [i for i, y in enumerate(values) if len(y) >= MIN_BOX]
        if boxed:
            box = ax.boxplot(
                [values[i] for i in boxed],
                positions=boxed,
                widths=0.5,
                showfliers=False,
                patch_artist=True,
                medianprops={"color": "#333333"},
            )
            for patch, i in zip(box["boxes"], boxed):
                patch.set_facecolor(colors[keys[i]])
                patch.set_alpha(0.3)
        for i, (k, y) in enumerate(zip(keys, values)):
            ax.scatter(i + jitter(len(y), seed=i), y, s=24, color=colors[k], zorder=3, edgecolor="black", linewidth=0.4)
            ax.scatter([i], [stats.iqm(y)], marker="D", s=30, color="black", zorder=4, label="IQM" if i == 0 else None)
        threshold(ax, threshold_of(s))
        ax.set_xticks(range(len(keys)), keys, rotation=20 if len(keys) > 4 else 0)
        ax.set_ylabel("test return (mean over episodes)")
        ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize="small")
    ax.set_title(title(s, "test scores"))
    note(fig, missing_note(data.missing, slug))
    return fig


def iqm_ci(data: FigureData, slug: str | None, options: FigureOptions):
    """Interquartile mean of the test score per label with its stratified bootstrap CI."""
    s, alpha = data.env(slug), options.alpha
    group, keys, colors = groups(s)
    table = stats.summarize(s, by=group, reps=options.reps, alpha=alpha, seed=options.seed).set_index(group)
    fig, axes = new_figure(height=max(2.0, 0.45 * len(keys) + 1.2))
    ax = axes[0, 0]
    if table.empty:
        empty(ax, "no runs yet")
    else:
        for i, k in enumerate(keys):
            r = table.loc[k]
            ax.errorbar(
                [r["iqm"]],
                [i],
                xerr=[[r["iqm"] - r["iqm_lo"]], [r["iqm_hi"] - r["iqm"]]],
                fmt="o",
                color=colors[k],
                capsize=3,
                markersize=6,
            )
            ax.text(r["iqm_hi"], i, f"  n={int(r['n'])}", va="center", fontsize=8, color="#444444")
        ax.set_yticks(range(len(keys)), keys)
        ax.invert_yaxis()
        ax.margins(x=0.15)  # room for the n= labels
        threshold(ax, threshold_of(s), horizontal=False)
        ax.set_xlabel(f"IQM of test return ({100 * (1 - alpha):.0f}% bootstrap CI)")
    ax.set_title(title(s, "interquartile mean"))
    note(fig, missing_note(data.missing, slug))
    return fig


POI_MIN_WIDTH = 0.03
"""Narrowest interval the probability-of-improvement figure draws (a zero-width one shows as this)."""


def improvement(data: FigureData, slug: str | None, options: FigureOptions):
    """Probability that each tree variant beats each baseline on test score, with CI."""
    s, alpha = data.env(slug), options.alpha
    table = (
        stats.improvement_table(s, reps=options.reps, alpha=alpha, seed=options.seed) if not s.empty else pd.DataFrame()
    )
    fig, axes = new_figure(height=max(2.0, 0.4 * len(table) + 1.2))
    ax = axes[0, 0]
    if table.empty:
        empty(ax, "no tree and baseline runs to compare")
    else:
        for i, r in enumerate(table.itertuples()):
            # clip_on=False: a probability of 0 or 1 sits on the axis edge, drawn whole; an
            # interval narrower than POI_MIN_WIDTH is drawn that wide, so it shows as an interval
            lo, hi = min(r.poi_lo, r.poi - POI_MIN_WIDTH / 2), max(r.poi_hi, r.poi + POI_MIN_WIDTH / 2)
            ax.errorbar(
                [r.poi],
                [i],
                xerr=[[r.poi - lo], [hi - r.poi]],
                fmt="o",
                color=style.color(r.label_x),
                capsize=4,
                elinewidth=2,
                markersize=6,
                clip_on=False,
                gid=f"poi:{r.label_x}>{r.label_y}",
            )
        ax.set_yticks(range(len(table)), [f"P({x} > {y})" for x, y in zip(table["label_x"], table["label_y"])])
        ax.invert_yaxis()
        ax.axvline(0.5, **style.THRESHOLD_STYLE)
        ax.set_xlim(-0.04, 1.04)
        ax.set_xlabel(f"probability of improvement ({100 * (1 - alpha):.0f}% bootstrap CI)")
    ax.set_title(title(s, "tree vs baselines"))
    note(fig, missing_note(data.missing, slug))
    return fig


def sweep(data: FigureData, slug: str | None, options: FigureOptions):
    """Final test score against each hyperparameter that varies between experiments."""
    s = data.env(slug).dropna(subset=["test_mean"])
    columns = swept_columns(s) or ["experiment"]
    fig, axes = new_figure(width=max(4.0, 3.2 * len(columns)), ncols=len(columns), sharey=True)
    for ax, column in zip(axes[0], columns):
        values = sorted(s[column].dropna().unique(), key=_sort_key)
        for label in style.labels_in_order(s["label"]):
            rows = s[s["label"] == label]
            xs = [values.index(v) for v in rows[column]]
            ax.scatter(
                np.asarray(xs) + jitter(len(xs), 0.08),
                rows["test_mean"],
                s=14,
                color=style.color(label),
                alpha=0.7,
                label=label,
            )
            medians = [rows[rows[column] == v]["test_mean"].median() for v in values]
            ax.plot(range(len(values)), medians, "-", color=style.color(label), linewidth=1.2)
        ax.set_xticks(range(len(values)), [_fmt_value(v) for v in values])
        ax.set_xlabel(column)
        threshold(ax, threshold_of(s))
    axes[0, 0].set_ylabel("test return")
    axes[0, 0].legend(loc="best")
    fig.suptitle(title(s, "sweep (points: runs; lines: medians)"), fontsize=10, fontweight="bold")
    note(fig, missing_note(data.missing, slug))
    return fig


def _sort_key(v: Any) -> tuple:
    try:
        return (0, float(v), "")
    except (TypeError, ValueError):
        return (1, 0.0, str(v))


def _fmt_value(v: Any) -> str:
    if isinstance(v, float) and v.is_integer():
        return str(int(v))
    return str(v)
