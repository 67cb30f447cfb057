"""The growth tables (thesis ch. 3): `growth_counts_latex`, how often the trees grew on every
environment, and `growth_latex`, the growth comparison of one environment with growth
variants (tree_es.study.growth).
"""

from __future__ import annotations

from collections.abc import Sequence

import pandas as pd

from ...experiments import Experiment, env_display
from .. import growth
from ..aggregate import main_runs
from ..latex import cell_number, cell_steps, tex_escape, texttt
from .layout import footnote, missing_text, preamble, tabular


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
    lines = preamble(
        "results/summary.csv",
        "How often the trees grew: per environment and tree model, the runs "
        "whose tree grew at least once and the growths of all its runs together.",
        "tab:growth-counts",
    )
    if blocks:
        lines += tabular(["Environment", "Model", "Runs that grew", "Growths"], blocks, "llrr")
    else:
        lines.append(r"\emph{No environment has tree runs.}")
    return "\n".join(lines + footnote([missing_text(main_runs(missing), tex=True)])) + "\n"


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
    lines = preamble("results/summary.csv", f"{texttt(env)}: growth comparison {terms}.", f"tab:growth-{slug}")
    level = f"{100 * (1 - alpha):.0f}\\%"
    lines += tabular(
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
    return "\n".join(lines + footnote([note, missing_text(gone, tex=True)])) + "\n"


def growth_slugs(experiments: Sequence[Experiment]) -> list[str]:
    """The environments with growth variants (rows with role growth), in table order."""
    return list(dict.fromkeys(e.slug for e in experiments if e.role == "growth"))
