"""The comparison's tables across models (thesis ch. 3): `stats_latex` the interquartile means
with their bootstrap intervals and `improvement_latex` the probabilities of improvement
(tree_es.study.stats), `primary_latex` the verdicts of the pre-registered primary family
(tree_es.study.primary), `aggregate_latex` the environments pooled on the fixed anchors
(tree_es.study.anchors), the sanity checks left out.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import pandas as pd

from ...experiments import env_display
from .. import primary, stats
from ..aggregate import group_column, groups_in_order
from ..latex import cell_number, tex_escape, texttt
from .layout import footnote, missing_text, preamble, tabular


def stats_latex(
    summary: pd.DataFrame, missing: pd.DataFrame, reps: int = 2000, alpha: float = 0.05, seed: int = 0
) -> str:
    """IQM of the test return with its bootstrap CI per environment and label."""

    group = group_column(summary)
    blocks = []
    for _slug, s in summary.groupby("slug", sort=False):
        table = stats.summarize(s, by=group, reps=reps, alpha=alpha, seed=seed).set_index(group)
        env = env_display(s["env"].iloc[0], s["env_kwargs"].iloc[0])
        block = []
        for i, key in enumerate(groups_in_order(s, group)):
            r = table.loc[key]
            block.append(
                [
                    tex_escape(env) if i == 0 else "",
                    tex_escape(key),
                    str(int(r["n"])),
                    cell_number(r["median"]),
                    cell_number(r["iqm"]),
                    f"[{cell_number(r['iqm_lo'])}, {cell_number(r['iqm_hi'])}]",
                ]
            )
        blocks.append(block)
    level = f"{100 * (1 - alpha):.0f}\\%"
    lines = preamble(
        "results/summary.csv",
        f"Interquartile mean (IQM) of the test return with {level} "
        "stratified bootstrap confidence intervals (Agarwal et al., 2021).",
        "tab:stats",
    )
    lines += tabular(["Environment", "Model", "$n$", "Median", "IQM", f"{level} CI"], blocks, "llrrrr")
    return "\n".join(lines + footnote([missing_text(missing, tex=True)])) + "\n"


def improvement_latex(
    summary: pd.DataFrame, missing: pd.DataFrame, reps: int = 2000, alpha: float = 0.05, seed: int = 0
) -> str:
    """Probability that each tree variant beats each baseline, with its bootstrap CI."""

    blocks = []
    for _slug, s in summary.groupby("slug", sort=False):
        table = stats.improvement_table(s, reps=reps, alpha=alpha, seed=seed)
        if table.empty:
            continue
        env = env_display(s["env"].iloc[0], s["env_kwargs"].iloc[0])
        blocks.append(
            [
                [
                    tex_escape(env) if i == 0 else "",
                    tex_escape(r.label_x),
                    tex_escape(r.label_y),
                    f"{r.n_x}/{r.n_y}",
                    cell_number(r.poi, 2),
                    f"[{cell_number(r.poi_lo, 2)}, {cell_number(r.poi_hi, 2)}]",
                ]
                for i, r in enumerate(table.itertuples())
            ]
        )
    level = f"{100 * (1 - alpha):.0f}\\%"
    lines = preamble(
        "results/summary.csv",
        f"Probability of improvement $P(X > Y)$ of tree variants $X$ "
        f"over baselines $Y$ on the test return, with {level} bootstrap confidence intervals.",
        "tab:poi",
    )
    if blocks:
        lines += tabular(["Environment", "$X$", "$Y$", "$n_X/n_Y$", "$P(X>Y)$", f"{level} CI"], blocks, "lllrrr")
    else:
        lines.append(r"\emph{No environment has both tree and baseline runs.}")
    return "\n".join(lines + footnote([missing_text(missing, tex=True)])) + "\n"


def primary_latex(summary: pd.DataFrame, family: primary.Family, seed: int = 0) -> str:
    """The verdict table: the registered primary comparisons (tree_es.study.primary) with raw
    and Holm p, the smallest p their runs could give (raw and after Holm) and the verdict; a
    plain statement when nothing is registered yet."""
    tests = primary.family_tests(summary, family, seed)
    caption = (
        "The pre-registered primary comparisons: the only tests with a verdict, Holm's correction over "
        f"the {len(family.comparisons)} the family lists and no others at level {family.alpha:g} (one not yet "
        "registered counts as $p = 1$). Smallest $p$: what the most extreme outcome would give "
        "with these runs per arm, raw and after the correction; a comparison whose corrected smallest "
        "$p$ exceeds the level could not be significant whatever the scores."
    )
    lines = preamble("results/summary.csv, config/primary.yaml", caption, "tab:primary")
    if tests.empty:
        lines.append(
            r"\emph{The primary family is not yet registered (\texttt{config/primary.yaml} lists "
            f"{len(family.comparisons)} comparisons, none fixed): no comparison is tested and the chapter "
            r"prints no verdict.}"
        )
        return "\n".join(lines) + "\n"
    block = []
    for r in tests.itertuples():
        counts = r.statistic in ("solved", "walks")
        est = (
            f"{r.estimate_tree}/{r.n_tree} vs {r.estimate_baseline}/{r.n_baseline}"
            if counts
            else f"{cell_number(r.estimate_tree)} vs {cell_number(r.estimate_baseline)}"
        )
        block.append(
            [
                tex_escape(r.env),
                f"{tex_escape(r.tree)} vs {tex_escape(r.baseline)}",
                tex_escape(r.statistic),
                tex_escape(r.alternative),
                f"{r.n_tree}/{r.n_baseline} ({r.seeds})",
                est,
                f"{r.p:.3g}",
                f"{r.p_holm:.3g}",
                f"{r.min_p:.3g} / {r.min_p_holm:.3g}",
                tex_escape(str(r.verdict)),
            ]
        )
    header = ["Task", "Tree vs baseline", "Statistic", "Sides", "Runs (reg.)", "Estimate", "$p$", "$p_H$"]
    header += ["Smallest $p$ / $p_H$", "Verdict"]
    lines += tabular(header, [block], "llllrrrrrl")
    note = (
        "Runs: tree/baseline runs tested, pre-registered seeds per arm in brackets. Estimate: mean test "
        "return per arm, or runs that count out of runs for a count statistic."
    )
    return "\n".join(lines + footnote([note])) + "\n"


def aggregate_latex(
    summary: pd.DataFrame,
    missing: pd.DataFrame,
    anchors: Mapping[str, float],
    exclude: Sequence[str] = (),
    reps: int = 2000,
    alpha: float = 0.05,
    seed: int = 0,
) -> str:
    """Per label across environments: the IQM of normalized test scores with its stratified
    bootstrap CI (tree_es.study.stats.aggregate_table), one environment set for every model,
    the environments named in `exclude` (the sanity checks, by display name) left out."""
    frame = summary.assign(env=summary["slug"])
    skip = [slug for slug, name in zip(summary["slug"], _names(summary)) if name in set(exclude)]
    _, envs, dropped = stats.aggregate_set(frame, anchors, exclude=skip)
    table = stats.aggregate_table(frame, anchors, reps=reps, alpha=alpha, seed=seed, exclude=skip)
    rows = table.set_index("label")
    block = [
        [
            tex_escape(k),
            str(int(rows.loc[k, "n"])),
            cell_number(rows.loc[k, "iqm"], 2),
            f"[{cell_number(rows.loc[k, 'iqm_lo'], 2)}, {cell_number(rows.loc[k, 'iqm_hi'], 2)}]",
        ]
        for k in groups_in_order(summary, "label")
        if k in rows.index
    ]
    level = f"{100 * (1 - alpha):.0f}\\%"
    names = ", ".join(texttt(env_display_of(summary, slug)) for slug in envs) or "none"
    caption = (
        f"Environments pooled ({names}): interquartile mean of the test returns normalized on fixed anchors "
        f"(0: a uniformly random policy, 1: the solve threshold), with {level} stratified bootstrap intervals."
    )
    lines = preamble("results/summary.csv, results/random_policy.csv", caption, "tab:aggregate")
    if block:
        lines += tabular(["Model", "Runs", "IQM", f"{level} CI"], [block], "lrrr")
    else:
        lines.append(r"\emph{No environment has a random-policy anchor and a solve threshold above it.}")
    notes = []
    if dropped:
        notes.append(
            "Left out, for want of runs on every pooled environment: " + ", ".join(tex_escape(d) for d in dropped) + "."
        )
    if skip:
        notes.append("Sanity checks left out: " + ", ".join(texttt(x) for x in dict.fromkeys(exclude)) + ".")
    return "\n".join(lines + footnote([*notes, missing_text(missing, tex=True)])) + "\n"


def _names(summary: pd.DataFrame) -> list[str]:
    return [env_display(e, k) for e, k in zip(summary["env"], summary["env_kwargs"])]


def env_display_of(summary: pd.DataFrame, slug: str) -> str:
    """The display name of the env with this slug in the summary."""
    row = summary[summary["slug"] == slug].iloc[0]
    return env_display(row["env"], row["env_kwargs"])
