"""The words of the chapter on growth and learning curves (thesis ch. 3): how often trees
grew, on what terms a growth variant is compared with the main rows, and where each model's
validation curve stood at the end of its budget.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import pandas as pd

from ..latex import join, textsf, texttt


def growth_reading(counts: pd.DataFrame) -> str:
    """Which environments' trees grew and which did not, in one or two sentences.

    `counts` is tree_es.study.growth.growth_counts keyed by the env's display name (`env`);
    an environment counts as grown when any of its tree runs grew.
    """
    if counts.empty:
        return "No tree was trained, so nothing could grow."
    per_env = counts.groupby("env", sort=False)[["runs", "grew"]].sum()
    grew = [rf"{texttt(env)} ({r.grew} of {r.runs} tree runs)" for env, r in per_env.iterrows() if r.grew > 0]
    none = [texttt(env) for env, r in per_env.iterrows() if r.grew == 0]
    if not grew:
        return f"No tree grew on any environment ({join(none)}): every final tree has its starting shape."
    text = f"Trees grew on {join(grew)}."
    if none:
        figures = "its growth figure is" if len(none) == 1 else "their growth figures are"
        text += f" No tree grew on {join(none)}, so {figures} left out."
    return text


def growth_sentence(e: str) -> str:
    """How often the trees of one env grew (macros of numbers.tex)."""
    return rf"Of the tree runs on \EnvName{e}, \Growths{e} (\GrowthsTotal{e} growths in all)."


def growth_comparison_sentence(e: str, slug: str, figure: bool) -> str:
    """The opening of an env's growth comparison: what is compared, on which terms, and where."""
    text = (
        rf"The growth comparison puts \GrowthVariants{e} of the table beside the "
        rf"main tree rows of their models, \GrowthTerms{e} (Table~\ref{{tab:growth-{slug}}}). "
        rf"Among them, \GrowthComparisonGrew{e}.\GrowthRepeats{e}"
    )
    if not figure:
        text += " No run of the comparison grew, so its growth figure is left out."
    return text


def growth_terms(same_budget: bool, same_seeds: bool, seeds: str) -> str:
    """On which terms a growth comparison compares: budgets and seeds, said as they are."""
    budget_ = "at the same budget" if same_budget else "at different budgets"
    seeds_ = f"on the same seeds ({seeds})" if same_seeds else "on different seeds"
    return f"{budget_} and {seeds_}"


def growth_repeats(repeats: Mapping[str, str]) -> str:
    """A sentence naming the variants whose runs repeat a main row's (empty when none does)."""
    if not repeats:
        return ""
    pairs = join([f"{texttt(v)} repeats {texttt(m)}" for v, m in repeats.items()])
    return f" Its settings are the main row's, so {pairs}, seed by seed: the two lines are one result."


def curves_at_end(curves: Sequence[tuple[str, str, str, str]], budget: str | None = None) -> str:
    """Whether each model's validation curve was still rising when the budget ran out, as one
    sentence; empty when there are no curves.

    `curves` holds (label, gain over the last fifth of the steps, gain over the fifth
    before, state) per model, the gains formatted already, from
    tree_es.study.flatness.late_gains; the state is ``rising``, ``flat`` or ``solved`` (every
    run stopped on solving, so its curve ended when it solved, not when the budget ran out).
    `budget` is the steps the gains span (the budget's last fifth), formatted.
    """
    if not curves:
        return ""
    span = f"the last fifth of the {budget} environment steps" if budget else "the last fifth of the environment steps"

    def part(rows: Sequence[tuple[str, str, str, str]], first: bool) -> str:
        one = len(rows) == 1
        noun = ("the validation curve of " if one else "the validation curves of ") if first else ""
        noun = noun or ("that of " if one else "those of ")
        names = join([textsf(label) for label, *_ in rows])
        gains = join([gain for _, gain, _, _ in rows])
        if rows[0][3] == "rising":
            before = join([b for _, _, b, _ in rows])
            verb = "was" if one else "were"
            return (
                f"{noun}{names} {verb} still rising (IQM {gains} in return over {span}, after {before} "
                "over the fifth before)"
            )
        return f"{noun}{names} had flattened (IQM {gains} in return over {span})"

    solved = [c for c in curves if c[3] == "solved"]
    rising = [c for c in curves if c[3] == "rising"]
    flat = [c for c in curves if c[3] == "flat"]
    groups = [rows for rows in (rising, flat) if rows]
    sentences = []
    if groups:
        text = "At the end of the budget, " + ", and ".join(part(rows, i == 0) for i, rows in enumerate(groups))
        if rising:
            whose = ("its" if len(rising) == 1 else "their") if not flat else "the"
            of = f" of {join([textsf(c[0]) for c in rising])}" if flat else ""
            text += f"; a larger budget might still raise {whose} scores{of}"
        sentences.append(text + ".")
    if solved:
        every = "every run of " + join([textsf(c[0]) for c in solved])
        sentences.append(
            f"{every[0].upper()}{every[1:]} stopped as soon as it solved the task, so its curve ends there and "
            "says nothing about the rest of the budget."
        )
    return " ".join(sentences)
