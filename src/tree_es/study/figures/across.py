"""The figure across environments (thesis ch. 3): normalized scores pooled over the tasks.

Each run's test score is put on its environment's fixed scale (tree_es.study.stats.normalized_scores:
0 a uniformly random policy, tree_es.study.anchors; 1 the solve threshold), then pooled per
model label over one set of environments for every model, the sanity checks left out
(stats.aggregate_set), every environment weighing the same: the IQM with its stratified
bootstrap CI and the performance profile with pointwise bands (Agarwal et al. 2021, sec. 4.1-4.3).
"""

from __future__ import annotations

import numpy as np

from ...experiments import env_display
from .. import stats, style
from .common import FigureData, FigureOptions, empty, missing_note, new_figure, note

TAUS = np.linspace(0.0, 1.2, 61)
"""Normalized-score thresholds of the performance profile (1 = the solve threshold)."""


def across_envs(data: FigureData, slug: str | None, options: FigureOptions):
    """Left: IQM of normalized test scores per label with CI; right: performance profiles."""
    raw = data.summary
    names = [env_display(e, k) for e, k in zip(raw["env"], raw["env_kwargs"].fillna(""))]
    skip = sorted({slug for slug, name in zip(raw["slug"], names) if name in set(options.sanity_checks)})
    s = raw.assign(env=raw["slug"])
    table = stats.aggregate_table(
        s, data.anchors, reps=options.reps, alpha=options.alpha, seed=options.seed, exclude=skip
    )
    fig, axes = new_figure(width=10.0, ncols=2)
    left, right = axes[0]
    if table.empty:
        for ax in axes[0]:
            empty(ax, "no runs yet")
        return fig
    keys = style.labels_in_order(table["label"])
    table = table.set_index("label")
    for i, k in enumerate(keys):
        r = table.loc[k]
        left.errorbar(
            [r["iqm"]],
            [i],
            xerr=[[r["iqm"] - r["iqm_lo"]], [r["iqm_hi"] - r["iqm"]]],
            fmt="o",
            color=style.color(k),
            capsize=3,
            markersize=6,
            clip_on=False,
        )
        envs = int(r["n_envs"])
        left.text(
            r["iqm_hi"],
            i,
            f"  {envs} env{'' if envs == 1 else 's'}, {int(r['n'])} runs",
            va="center",
            fontsize=8,
            color="#444444",
        )
    left.set_yticks(range(len(keys)), keys)
    left.invert_yaxis()
    left.margins(x=0.25)
    left.set_xlabel(f"IQM of normalized test score ({100 * (1 - options.alpha):.0f}% bootstrap CI)")
    profiles = stats.aggregate_profiles(
        s, data.anchors, TAUS, reps=options.reps, alpha=options.alpha, seed=options.seed, exclude=skip
    )
    for k in keys:
        p = profiles[profiles["label"] == k]
        right.plot(
            p["tau"], p["fraction"], color=style.color(k), linestyle=style.linestyle(k), label=k, gid=f"profile:{k}"
        )
        right.fill_between(p["tau"], p["lo"], p["hi"], color=style.color(k), alpha=0.15, linewidth=0)
    right.axvline(1.0, **style.THRESHOLD_STYLE, label="solve threshold")
    right.set_xlabel("normalized test score τ (0: random policy, 1: solve threshold)")
    right.set_ylabel("fraction of runs with score > τ")
    right.set_ylim(-0.02, 1.02)
    right.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)
    fig.suptitle("environments pooled: test scores on fixed anchors", fontweight="bold")
    note(fig, missing_note(data.missing))
    return fig
