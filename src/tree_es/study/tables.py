"""Tables of the results chapter (thesis ch. 3), from results/summary.csv and missing.csv.

`results_numbers` computes, per environment and model label, the numbers every results table
shows (runs, solved/total, test return mean and std over seeds, median env steps spent and to
solve, training and validation counted, median nodes, weights and wall time);
`results_latex` and `results_markdown` only format them. `hyperparameter_latex` lists the configuration in force, `stats_latex` and
`improvement_latex` the interquartile means and probabilities of improvement of tree_es.stats.
Every table of the comparison reads the role model rows only (tree_es.study.aggregate.main_runs);
`growth_counts_latex` says how often trees grew on every environment and `growth_latex` is
the growth comparison of one environment with growth variants (tree_es.study.growth).

LaTeX files are table bodies (caption, label, booktabs tabular, notes) to be ``\\input``
inside a ``table`` environment, as tree_es.paper does for ``tables/results_{slug}.tex``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from .. import config
from ..experiments import Experiment, env_display
from ..spec import Spec
from . import anchors as random_anchors
from . import budget, growth, primary, stats
from .aggregate import group_column, groups_in_order, main_runs, read_missing
from .latex import cell_number, cell_steps, cell_wall, tex_escape, texttt

NUMBER_COLUMNS = [
    "slug",
    "env",
    "group",
    "runs",
    "expected",
    "solved",
    "test_mean",
    "test_std",
    "train_steps",
    "val_steps",
    "steps_to_solve",
    "nodes",
    "weights",
    "wall_s",
]
RESULTS_NOTE = (
    "Test return: mean ± standard deviation over seeds of each run's mean over its test episodes. "
    "Steps (train + val): medians over runs of the env steps spent training and of those spent "
    "validating (the budget limits the first). Steps to solve: median over the solved runs of the "
    "env steps, training plus validation, until the incumbent's validation score first reached the "
    "threshold. Nodes, weights and wall time: medians over runs."
)
HEADER = [
    "Model",
    "Runs",
    "Solved",
    "Test return",
    "Steps (train + val)",
    "Steps to solve (train + val)",
    "Nodes",
    "Weights",
    "Wall time",
]


# ---- numbers --------------------------------------------------------------------------------
def _median(x: pd.Series) -> float:
    x = pd.to_numeric(x, errors="coerce").dropna()
    return float(x.median()) if len(x) else math.nan


def _column(frame: pd.DataFrame, name: str) -> pd.Series:
    """A summary column, or NaNs where the summary has none (run folders from before it)."""
    return frame[name] if name in frame.columns else pd.Series(math.nan, index=frame.index, dtype=float)


def results_numbers(summary: pd.DataFrame, missing: pd.DataFrame | None = None) -> pd.DataFrame:
    """Per environment and label (or experiment, in a sweep): the numbers of the results table.

    `runs` counts the runs in summary.csv, `expected` adds the missing ones; `test_mean` and
    `test_std` are the mean and sample standard deviation over seeds of each run's test
    mean; `train_steps` and `val_steps` the medians over runs of the env steps spent training
    and validating; `steps_to_solve` is the median over the solved runs (those whose test
    score reached the threshold) of the env steps, training plus validation
    (summary.csv train_val_steps_to_solve), until their incumbent's validation score first
    did, the same definition as the chapter's text.
    """
    missing = missing if missing is not None else pd.DataFrame(columns=["slug", "label", "experiment"])
    group = group_column(summary)
    rows = []
    for slug in dict.fromkeys(list(summary["slug"]) + list(missing.get("slug", []))):
        s = summary[summary["slug"] == slug]
        m = missing[missing["slug"] == slug]
        if s.empty and m.empty:
            continue
        env = env_display(s["env"].iloc[0], s["env_kwargs"].iloc[0]) if not s.empty else str(slug)
        keys = groups_in_order(s, group) + [k for k in dict.fromkeys(m.get(group, [])) if k not in set(s[group])]
        for key in keys:
            g = s[s[group] == key]
            scores = pd.to_numeric(g["test_mean"], errors="coerce").dropna()
            rows.append(
                {
                    "slug": slug,
                    "env": env,
                    "group": key,
                    "runs": len(g),
                    "expected": len(g) + int((m[group] == key).sum()),
                    "solved": int(g["solved"].astype(bool).sum()),
                    "test_mean": float(scores.mean()) if len(scores) else math.nan,
                    "test_std": float(scores.std(ddof=1)) if len(scores) > 1 else math.nan,
                    "train_steps": _median(_column(g, "env_steps")),
                    "val_steps": _median(_column(g, "val_env_steps")),
                    "steps_to_solve": _median(_column(g, budget.STEPS_TO_SOLVE)[g["solved"].astype(bool)]),
                    "nodes": _median(g["n_nodes"]),
                    "weights": _median(g["n_weights"]),
                    "wall_s": _median(g["wall_s"]),
                }
            )
    return pd.DataFrame(rows, columns=NUMBER_COLUMNS)


# ---- formatting -----------------------------------------------------------------------------
def _cells(r: pd.Series, tex: bool) -> list[str]:
    pm = r" $\pm$ " if tex else " ± "
    test = cell_number(r["test_mean"]) + ("" if not math.isfinite(r["test_std"]) else pm + cell_number(r["test_std"]))
    runs = f"{r['runs']}" if r["runs"] == r["expected"] else f"{r['runs']} of {r['expected']}"
    name = tex_escape(r["group"]) if tex else str(r["group"])
    return [
        name,
        runs,
        f"{r['solved']}/{r['runs']}",
        test,
        f"{cell_steps(r['train_steps'])} + {cell_steps(r['val_steps'])}",
        cell_steps(r["steps_to_solve"]),
        cell_number(r["nodes"], 0),
        cell_number(r["weights"], 0),
        cell_wall(r["wall_s"]),
    ]


def missing_text(missing: pd.DataFrame, slug: str | None = None, tex: bool = False) -> str | None:
    """A sentence naming the runs of the table that results/ lacks (None when complete)."""
    rows = missing if slug is None or missing.empty else missing[missing["slug"] == slug]
    if rows.empty:
        return None
    names = ", ".join(f"{e}/seed{s}" for e, s in zip(rows["experiment"], rows["seed"]))
    return f"Missing runs (not counted): {tex_escape(names) if tex else names}."


def _tabular(header: Sequence[str], blocks: Sequence[Sequence[Sequence[str]]], align: str) -> list[str]:
    lines = [rf"\begin{{tabular}}{{{align}}}", r"\toprule", " & ".join(header) + r" \\", r"\midrule"]
    for i, block in enumerate(blocks):
        if i:
            lines.append(r"\midrule")
        lines += [" & ".join(row) + r" \\" for row in block]
    return lines + [r"\bottomrule", r"\end{tabular}"]


def _notes(notes: Sequence[str | None]) -> list[str]:
    kept = [n for n in notes if n]
    return [r"\par\smallskip{\footnotesize " + " ".join(kept) + "}"] if kept else []


def _head(source: str, caption: str, label: str) -> list[str]:
    return [
        f"% Generated by tree_es.study.tables from {source}; do not edit.",
        rf"\caption{{{caption}}}",
        rf"\label{{{label}}}",
    ]


def results_latex(numbers: pd.DataFrame, missing: pd.DataFrame, slug: str | None = None) -> str:
    """The results table (booktabs) of one environment, or of all with an Environment column."""
    rows = numbers if slug is None else numbers[numbers["slug"] == slug]
    note = RESULTS_NOTE.replace("±", r"$\pm$")
    if slug is None:
        header = ["Environment", *HEADER]
        blocks = []
        for _slug, g in rows.groupby("slug", sort=False):
            block = [
                [tex_escape(g["env"].iloc[0]) if i == 0 else "", *_cells(r, True)]
                for i, (_, r) in enumerate(g.iterrows())
            ]
            blocks.append(block)
        caption, label, align = "Results of every environment and model.", "tab:results", "llrrrrrrrr"
    else:
        header = HEADER
        blocks = [[_cells(r, True) for _, r in rows.iterrows()]]
        env = rows["env"].iloc[0] if len(rows) else slug
        caption = f"{texttt(env)}: results per model."
        label, align = f"tab:results-{slug}", "lrrrrrrrr"
    lines = _head("results/summary.csv", caption, label) + _tabular(header, blocks, align)
    return "\n".join(lines + _notes([note, missing_text(missing, slug, tex=True)])) + "\n"


def results_markdown(
    numbers: pd.DataFrame,
    missing: pd.DataFrame,
    source: str = "Generated by tree_es.study.tables from results/summary.csv; do not edit.",
) -> str:
    """results/summary.md: the results tables of every environment in Markdown."""
    lines = ["# Results", "", source, ""]
    for slug, g in numbers.groupby("slug", sort=False):
        lines += [
            f"## {g['env'].iloc[0]}",
            "",
            "| " + " | ".join(HEADER) + " |",
            "|" + "---|" + "---:|" * (len(HEADER) - 1),
        ]
        lines += ["| " + " | ".join(_cells(r, False)) + " |" for _, r in g.iterrows()]
        note = missing_text(missing, slug)
        lines += ([""] + [note] if note else []) + [""]
    lines += [RESULTS_NOTE, ""]
    return "\n".join(lines)


def _hyper_value(spec: Spec, value: Any) -> str:
    key = spec.name
    special = spec.special_of(value)  # the word its field gives the cell, if any
    if special is not None and special.cell:
        return special.cell
    if key in ("hidden", "wrappers"):
        return ",".join(map(str, value)) or "none"
    if key == "max_env_steps":
        return cell_steps(value)
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


def hyperparameter_frame(experiments: Sequence[Experiment]) -> pd.DataFrame:
    """One row per experiment: name, env, label, seeds and every hyperparameter (as text).

    The fields and their order are TrainConfig's (`tree_es.config.hyperparameters`); "--"
    marks a field the row's model does not use (`tree_es.config.applies`).
    """
    rows = []
    specs = config.specs()
    for e in experiments:
        cfg = e.config.to_dict()
        row = {
            "experiment": e.name,
            "env": env_display(e.config.env, e.config.env_kwargs),
            "label": e.label,
            "seeds": str(e.seeds),
        }
        for key in config.hyperparameters():
            row[key] = _hyper_value(specs[key], cfg[key]) if config.applies(key, e.config.model) else "--"
        rows.append(row)
    return pd.DataFrame(rows)


def hyperparameter_latex(experiments: Sequence[Experiment], source: str) -> str:
    """The hyperparameters in force, one block per environment: a row per setting that varies
    between experiments, a column per experiment of the env (so the table stays narrow enough
    to print at the text's size), the settings every experiment shares in a note.

    "--" marks a field the row's model does not use (e.g. patience for mlp). A longtable, not
    a float: it breaks across pages where the environments' blocks need them.
    """
    frame = hyperparameter_frame(experiments)
    columns = config.hyperparameters()
    used = {c: set(frame[c]) - {"--"} for c in columns}
    varying = [c for c in columns if len(used[c]) > 1]
    constant = [c for c in columns if len(used[c]) == 1]
    width = max([len(g) for _, g in frame.groupby("env", sort=False)] or [1])
    align = "@{}l" + "r" * width + "@{}"
    head = [
        f"% Generated by tree_es.study.tables from {source}; do not edit.",
        r"{\footnotesize\setlength{\tabcolsep}{3pt}",
        rf"\begin{{longtable}}{{{align}}}",
        rf"\caption{{Hyperparameters of the experiments ({texttt(source)}), per environment: the settings "
        r"that differ between experiments; the others in the note.}\label{tab:hyperparameters}\\",
        r"\toprule",
        r"\endfirsthead",
        r"\toprule",
        r"\endhead",
        r"\bottomrule",
        r"\endlastfoot",
    ]
    lines = list(head)
    for i, (env, g) in enumerate(frame.groupby("env", sort=False)):
        pad = [""] * (width - len(g))
        if i:
            lines.append(r"\midrule")
        lines.append(rf"\multicolumn{{{width + 1}}}{{@{{}}l}}{{{texttt(env)}}} \\*")
        # experiment names stand rotated, so a column is as wide as its values, not its name
        names = [rf"\rotatebox{{70}}{{{tex_escape(x)}}}" for x in g["experiment"]]
        lines.append(" & ".join(["Experiment", *names, *pad]) + r" \\*")
        lines.append(r"\cmidrule(l){2-" + str(len(g) + 1) + "}")
        for key in ("label", "seeds", *varying):
            name = {"label": "model", "seeds": "seeds"}.get(key, key)
            lines.append(" & ".join([tex_escape(name), *[tex_escape(v) for v in g[key]], *pad]) + r" \\")
    lines.append(r"\end{longtable}")
    notes = []
    if constant:
        notes.append(
            "All experiments: " + ", ".join(f"{texttt(c)} = {tex_escape(next(iter(used[c])))}" for c in constant) + "."
        )
    specs = config.specs()
    notes += [sp.note for c in columns for sp in specs[c].special.values() if sp.note and sp.cell in used[c]]
    notes.append(r"--: not used by the model.")
    return "\n".join([*lines, r"\par\noindent{\footnotesize " + " ".join(notes) + "}", "}"]) + "\n"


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
    lines = _head(
        "results/summary.csv",
        f"Interquartile mean (IQM) of the test return with {level} "
        "stratified bootstrap confidence intervals (Agarwal et al., 2021).",
        "tab:stats",
    )
    lines += _tabular(["Environment", "Model", "$n$", "Median", "IQM", f"{level} CI"], blocks, "llrrrr")
    return "\n".join(lines + _notes([missing_text(missing, tex=True)])) + "\n"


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
    lines = _head(
        "results/summary.csv",
        f"Probability of improvement $P(X > Y)$ of tree variants $X$ "
        f"over baselines $Y$ on the test return, with {level} bootstrap confidence intervals.",
        "tab:poi",
    )
    if blocks:
        lines += _tabular(["Environment", "$X$", "$Y$", "$n_X/n_Y$", "$P(X>Y)$", f"{level} CI"], blocks, "lllrrr")
    else:
        lines.append(r"\emph{No environment has both tree and baseline runs.}")
    return "\n".join(lines + _notes([missing_text(missing, tex=True)])) + "\n"


def primary_latex(summary: pd.DataFrame, family: primary.Family, seed: int = 0) -> str:
    """The verdict table: the registered primary comparisons (tree_es.study.primary) with raw
    and Holm p, the smallest p their runs could give (raw and after Holm) and the verdict; a
    plain statement when nothing is registered yet."""
    tests = primary.family_tests(summary, family, seed)
    caption = (
        "The pre-registered primary comparisons: the only tests with a verdict, Holm's correction over "
        f"these alone at level {family.alpha:g}. Smallest $p$: what the most extreme outcome would give "
        "with these runs per arm, raw and after the correction; a comparison whose corrected smallest "
        "$p$ exceeds the level could not be significant whatever the scores."
    )
    lines = _head("results/summary.csv, config/primary.yaml", caption, "tab:primary")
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
    lines += _tabular(header, [block], "llllrrrrrl")
    note = (
        "Runs: tree/baseline runs tested, pre-registered seeds per arm in brackets. Estimate: mean test "
        "return per arm, or runs that count out of runs for a count statistic."
    )
    return "\n".join(lines + _notes([note])) + "\n"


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
    lines = _head("results/summary.csv, results/random_policy.csv", caption, "tab:aggregate")
    if block:
        lines += _tabular(["Model", "Runs", "IQM", f"{level} CI"], [block], "lrrr")
    else:
        lines.append(r"\emph{No environment has a random-policy anchor and a solve threshold above it.}")
    notes = []
    if dropped:
        notes.append(
            "Left out, for want of runs on every pooled environment: " + ", ".join(tex_escape(d) for d in dropped) + "."
        )
    if skip:
        notes.append("Sanity checks left out: " + ", ".join(texttt(x) for x in dict.fromkeys(exclude)) + ".")
    return "\n".join(lines + _notes([*notes, missing_text(missing, tex=True)])) + "\n"


def _names(summary: pd.DataFrame) -> list[str]:
    return [env_display(e, k) for e, k in zip(summary["env"], summary["env_kwargs"])]


def env_display_of(summary: pd.DataFrame, slug: str) -> str:
    """The display name of the env with this slug in the summary."""
    row = summary[summary["slug"] == slug].iloc[0]
    return env_display(row["env"], row["env_kwargs"])


def growth_counts_latex(summary: pd.DataFrame, missing: pd.DataFrame) -> str:
    """Per environment and tree label of the comparison: how many runs grew, and how often."""
    counts = growth.growth_counts(summary)
    blocks = []
    for _slug, g in counts.groupby("slug", sort=False):
        env = env_display(g["env"].iloc[0], g["env_kwargs"].iloc[0])
        blocks.append(
            [
                [tex_escape(env) if i == 0 else "", tex_escape(r.label), f"{r.grew} of {r.runs}", str(r.growths)]
                for i, r in enumerate(g.itertuples())
            ]
        )
    lines = _head(
        "results/summary.csv",
        "How often the trees grew: per environment and tree model, the runs "
        "whose tree grew at least once and the growths of all its runs together.",
        "tab:growth-counts",
    )
    if blocks:
        lines += _tabular(["Environment", "Model", "Runs that grew", "Growths"], blocks, "llrr")
    else:
        lines.append(r"\emph{No environment has tree runs.}")
    return "\n".join(lines + _notes([missing_text(main_runs(missing), tex=True)])) + "\n"


def _breakable(name: str) -> str:
    """An experiment name escaped, breakable after each underscore (a narrow column wraps it)."""
    return tex_escape(name).replace(r"\_", r"\_\allowbreak{}")


def growth_latex(
    summary: pd.DataFrame, missing: pd.DataFrame, slug: str, reps: int = 2000, alpha: float = 0.05, seed: int = 0
) -> str:
    """The growth comparison of one env: each growth variant and the main tree row of its label."""
    numbers = growth.growth_numbers(summary, slug, reps, alpha, seed)
    rows = summary[summary["slug"] == slug]
    env = env_display(rows["env"].iloc[0], rows["env_kwargs"].iloc[0]) if len(rows) else slug
    block = []
    for r in numbers.itertuples():
        name = _breakable(r.experiment) + (" (main)" if r.role == "model" else "")
        if r.same_as:
            name += f" (the runs of {_breakable(r.same_as)})"
        block.append(
            [
                name,
                tex_escape(r.rule),
                str(r.runs),
                f"{cell_number(r.growths_mean, 1)} ({r.growths_min}--{r.growths_max})",
                cell_number(r.nodes, 0),
                f"{cell_number(r.iqm)} [{cell_number(r.iqm_lo)}, {cell_number(r.iqm_hi)}]",
                cell_steps(r.steps),
            ]
        )
    same_budget, same_seeds = growth.equal_terms(growth.comparison_runs(summary, slug))
    terms = {
        (True, True): "at equal budgets, on the same seeds",
        (True, False): "at equal budgets, on different seeds",
        (False, True): "on the same seeds, at different budgets",
        (False, False): "at different budgets and on different seeds",
    }[(same_budget, same_seeds)]
    lines = _head("results/summary.csv", f"{texttt(env)}: growth comparison {terms}.", f"tab:growth-{slug}")
    level = f"{100 * (1 - alpha):.0f}\\%"
    lines += _tabular(
        ["Experiment", "Growth rule", "Runs", "Growths per run", "Nodes", f"Test IQM [{level} CI]", "Env steps"],
        [block],
        "p{0.2\\linewidth}p{0.28\\linewidth}rrrrr",
    )
    wanted = set(numbers["experiment"])
    if not missing.empty:
        roles = missing["role"] if "role" in missing.columns else pd.Series("model", index=missing.index)
        missing = missing[(missing["slug"] == slug) & (missing["experiment"].isin(wanted) | (roles == "growth"))]
    gone = missing
    note = (
        "Growths per run: mean (min--max). Nodes: median final size. Test IQM: interquartile mean over "
        "seeds of each run's test mean, with its stratified bootstrap interval. Env steps: median over runs "
        "of training plus validation steps. (main): the row of the study's comparison, on the seeds the "
        "variants ran. (the runs of ...): a variant whose runs repeat a main row's, seed by seed."
    )
    return "\n".join(lines + _notes([note, missing_text(gone, tex=True)])) + "\n"


def growth_slugs(experiments: Sequence[Experiment]) -> list[str]:
    """The environments with growth variants (rows with role growth), in table order."""
    return list(dict.fromkeys(e.slug for e in experiments if e.role == "growth"))


TABLES = ("results", "stats", "poi", "primary", "aggregate", "growth_counts", "hyperparameters")
"""The tables over all environments: paper/tables/{name}.tex (with results/summary.md and one
results_{slug}.tex per environment, what the tables rule writes)."""


# ---- the pipeline's entry point -------------------------------------------------------------
def write_tables(
    summary_csv: str | Path,
    missing_csv: str | Path,
    experiments: Sequence[Experiment],
    table_source: str,
    outputs: dict[str, str | Path],
    per_env: dict[str, str | Path],
    reps: int = 2000,
    alpha: float = 0.05,
    seed: int = 0,
    growth_tables: dict[str, str | Path] | None = None,
    primary_yaml: str | Path | None = None,
    anchors_csv: str | Path | None = None,
    sanity_checks: Sequence[str] = (),
) -> None:
    """Write every table: `outputs` maps each of TABLES and markdown to its path, `per_env`
    each environment's slug to its results table, `growth_tables` each environment with
    growth variants to its growth comparison, `primary_yaml` the primary family
    (config/primary.yaml), `anchors_csv` the random policy's returns (results/random_policy.csv)
    and `sanity_checks` the envs the aggregate leaves out. The comparison's tables read role model rows."""
    everything = pd.read_csv(summary_csv)
    all_missing = read_missing(missing_csv)
    summary, missing = main_runs(everything), main_runs(all_missing)
    numbers = results_numbers(summary, missing)
    texts: dict[str | Path, str] = {
        "results": results_latex(numbers, missing),
        "stats": stats_latex(summary, missing, reps, alpha, seed),
        "poi": improvement_latex(summary, missing, reps, alpha, seed),
        "primary": primary_latex(summary, primary.load_family(primary_yaml), seed),
        "aggregate": aggregate_latex(
            summary, missing, random_anchors.read_anchors(anchors_csv), sanity_checks, reps, alpha, seed
        ),
        "growth_counts": growth_counts_latex(everything, all_missing),
        "hyperparameters": hyperparameter_latex(experiments, table_source),
        "markdown": results_markdown(numbers, missing),
    }
    texts.update({path: results_latex(numbers, missing, slug) for slug, path in per_env.items()})
    growth_tables = growth_tables or {}
    texts.update(
        {path: growth_latex(everything, all_missing, slug, reps, alpha, seed) for slug, path in growth_tables.items()}
    )
    paths: dict[str | Path, str | Path] = dict(outputs.items())
    paths.update((path, path) for path in [*per_env.values(), *growth_tables.values()])
    for key, text in texts.items():
        path = Path(paths[key])
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
