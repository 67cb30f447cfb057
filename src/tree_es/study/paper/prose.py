"""Words of the results chapter (thesis ch. 3) that follow the data: verdicts, config phrases,
comparisons and the reading of the hypothesis (a tree beats the continuous baselines).

Each function turns numbers (already formatted by tree_es.study.latex) or summary columns into
a clause; tree_es.study.paper.numbers stores the clauses as macros, and
tree_es.study.paper.sections writes the sentences of each environment's section.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence

import pandas as pd

from ...config import TrainConfig
from .. import budget
from ..aggregate import TREE_PREFIX
from ..latex import MISSING, fmt_int, fmt_steps, isnan, join, label_macro, tex_escape, textsf, texttt
from .data import as_bool, column, labels_in_order, median, single_leaf

BASELINES = ("linear", "mlp")
BASELINE_NAMES = {"linear": "the linear policy", "mlp": "the MLP"}

VERDICTS = {
    "better": "outperformed",
    "worse": "was outperformed by",
    "tie": "was not told apart from",
    "undecidable": "could not, with these seeds, be told apart from",
    "none": "could not be compared with",
}
"""Verb phrase for "the tree ... the baseline", from the exact permutation test of the two
models' test scores with Holm's correction over every comparison made
(tree_es.study.significance.compare): significant with the tree ahead (better) or behind
(worse); not significant (tie); or not significant because no outcome of so few seeds could
be, after the correction (undecidable). The probability of improvement and its bootstrap CI
are reported beside it as the effect size.
"""

TEST_KEYS = {
    "supports": "better",
    "contradicts": "worse",
    "undecided": "tie",
    "cannot be decided with these seeds": "undecidable",
}
"""VERDICTS key of each verdict word of tree_es.study.significance.compare."""


READINGS = {
    "support": "as the hypothesis predicts",
    "against": "contrary to what the hypothesis predicts",
    "open": "which, with this number of seeds, neither confirms nor contradicts the hypothesis",
    "none": "so the hypothesis cannot be judged on this environment",
}
"""How an env's verdicts read against the hypothesis (a tree beats the continuous baselines)."""

STAGNATION_PHRASES = {
    "train": "the best training score",
    "validation": "the validation score on the fixed validation episodes",
}
RESTART_PHRASES = {
    "cold": "CMA-ES restarts from the grown weight vector with a fresh covariance and the initial step size",
    "warm": "CMA-ES continues from the grown weight vector with the step size and covariance "
    "it had learned, the copied nodes inheriting those of the leaf they copy",
}
SPECIAL_VALUES = {"popsize": {0: r"pycma's default (\(4 + \lfloor 3 \ln n \rfloor\) for \(n\) weights)"}}
"""Config values that are not numbers of their kind, and how the prose names them."""


def verdict(test_verdict: str | None) -> str:
    """Key of VERDICTS for a verdict word of significance.compare (None: no comparison)."""
    return "none" if test_verdict is None else TEST_KEYS[test_verdict]


def stop_rule(frame: pd.DataFrame) -> str:
    """How runs stopped besides the budget: on solving (validation), in all, some or no runs."""
    on = frame["stop_on_solve"].map(as_bool) if "stop_on_solve" in frame.columns else pd.Series([True] * len(frame))
    solve = "as soon as its incumbent reached the solve threshold on the validation episodes"
    if on.all():
        return solve + ", or else"
    if on.any():
        return f"(in the experiments set to stop on solving) {solve}, or else"
    return ""


def choice_phrase(frame: pd.DataFrame, name: str, phrases: Mapping[str, str], default: str) -> str:
    """The phrase of a config choice in force; per value, naming the column, when runs differ."""
    values = list(dict.fromkeys(frame[name].dropna().astype(str))) if name in frame.columns else []
    values = values or [default]
    if len(values) == 1:
        return phrases.get(values[0], tex_escape(values[0]))
    return "; ".join(f"{phrases.get(v, tex_escape(v))} ({texttt(name)} = {texttt(v)})" for v in values)


def obs_scaling_sentence(frame: pd.DataFrame) -> str:
    """How observations reach the models (config obs_scaling), as a sentence."""
    raw = "Observations reach the models as the environment returns them, unscaled."
    scaled = (
        r"Observations are scaled by the finite bounds of the observation space to "
        r"\([-1, 1]\) before they reach a model; unbounded dimensions pass unchanged."
    )
    values = set(frame["obs_scaling"].dropna().astype(str)) if "obs_scaling" in frame.columns else {"none"}
    if values <= {"none"}:
        return raw
    if values == {"bounds"}:
        return scaled
    names = join([texttt(x) for x in sorted(frame.loc[frame["obs_scaling"] == "bounds", "experiment"].unique())])
    return (
        rf"Observations reach the models unscaled, except in {names}, where they are scaled by "
        r"the finite bounds of the observation space to \([-1, 1]\)."
    )


def config_phrase(frame: pd.DataFrame, name: str, kind: str) -> str:
    """A config column over all runs: its value if one, "a to b" if numbers vary, else a list.

    Special values (popsize 0: pycma's default) are named in words, apart from the range of
    the others: "pycma's default (...) or 40".
    """
    if name not in frame.columns or frame[name].dropna().empty:
        return MISSING
    values = frame[name].dropna()
    if kind == "text":
        return join([tex_escape(v) for v in dict.fromkeys(values.astype(str))])
    x = pd.to_numeric(values, errors="coerce").dropna()
    if x.empty:
        return MISSING
    special = SPECIAL_VALUES.get(name, {})
    words = [special[v] for v in sorted(special) if (x == v).any()]
    x = x[~x.isin(list(special))]

    def one(v: float) -> str:
        if kind == "steps":
            return fmt_steps(v)
        return fmt_int(v) if kind == "int" else f"{v:g}".replace("-", r"\ensuremath{-}")

    if len(x):
        lo, hi = float(x.min()), float(x.max())
        words.append(one(lo) if lo == hi else f"{one(lo)} to {one(hi)}")
    return " or ".join(words)


def comparison(e: str, tree: str | None, keys: Mapping[str, str], m: Mapping[str, str]) -> tuple[str, str]:
    """The best tree against each baseline that ran, in words: (verdicts, IQM scores).

    Only baselines with runs on the env are named; the text holds the numbers themselves
    (already formatted from the data), so a macro that holds it can stand anywhere.
    """
    if tree is None:
        return "no tree variant ran on this environment", "no tree variant ran"
    ran = [b for b in BASELINES if keys.get(b, "none") != "none"]
    head = f"the best tree variant, {textsf(tree)},"
    if not ran:
        return (
            head + " had no continuous baseline to be compared with",
            f"the best tree variant reached {m[f'BestTreeIqm{e}']}",
        )
    parts = []
    for b in ran:
        i = label_macro(b)
        parts.append(
            f"{m[f'TreeVs{i}Verdict{e}']} {BASELINE_NAMES[b]} (probability of improvement "
            f"{m[f'TreeVs{i}Poi{e}']}, {m['ConfidencePct']} CI {m[f'TreeVs{i}PoiLo{e}']} "
            f"to {m[f'TreeVs{i}PoiHi{e}']}; exact permutation test, Holm-corrected "
            f"\\(p = {m[f'TreeVs{i}PHolm{e}']}\\))"
        )
    scores = [f"the best tree variant reached {m[f'BestTreeIqm{e}']}"]
    scores += [f"{BASELINE_NAMES[b]} {m[f'IqmTest{e}{label_macro(b)}']}" for b in ran]
    return head + " " + join(parts), join(scores)


def reading(keys: Mapping[str, str]) -> str:
    """Key of READINGS from the verdicts of the best tree against each baseline."""
    found = [k for k in keys.values() if k != "none"]
    if not found:
        return "none"
    if "worse" in found:
        return "against"
    if all(k == "better" for k in found):
        return "support"
    return "open"


def hypothesis(readings: Sequence[str]) -> str:
    """One clause on the hypothesis over all envs, from each env's key of READINGS."""
    judged = [r for r in readings if r != "none"]
    n, support, against = len(judged), judged.count("support"), judged.count("against")
    if n == 0:
        return "the data cannot judge the hypothesis: no environment has runs of both a tree and a continuous baseline"
    if support == n:
        return "the data support the hypothesis on every environment where it could be tested"
    if against == n:
        return "the data contradict the hypothesis on every environment where it could be tested"
    if support:
        text = f"the data support the hypothesis on {support} of the {n} environments where it could be tested"
        return text + (f", contradict it on {against}" if against else "") + " and leave it open on the rest"
    if against:
        return (
            f"the data do not support the hypothesis: on no environment did the best tree beat "
            f"every continuous baseline, and on {against} of {n} it lost to one"
        )
    return (
        "the data neither support nor contradict the hypothesis: on no environment did the "
        "seeds separate the best tree from the continuous baselines"
    )


def sanity_checks_reading(names: Sequence[str]) -> str:
    """The discussion's sentence on the environments the config marks as sanity checks (LaTeX names)."""
    if not names:
        return ""
    are = "is a sanity check" if len(names) == 1 else "are sanity checks"
    return (
        f"{join(list(names))} {are} of the pipeline (Section~\\ref{{sec:setup}}): "
        f"{'its verdicts stand' if len(names) == 1 else 'their verdicts stand'} in the tables, "
        "but they are left out of these counts and of the reading of the hypothesis."
    )


def seeds_reading(tests: pd.DataFrame, alpha: float) -> str:
    """Whether the seeds could reach significance at all, from significance.compare's rows."""
    n = len(tests)
    if n == 0:
        return "No tree variant and continuous baseline ran on the same environment, so no test was made."
    cannot = int((tests["verdict"] == "cannot be decided with these seeds").sum())
    head = (
        f"Each tree variant was compared with each continuous baseline by an exact permutation test "
        f"of the difference of mean test scores (two-sided), with Holm's correction over the {n} "
        f"comparisons made"
    )
    if cannot == 0:
        return head + "."
    which = "none" if cannot < n else "any"
    return (
        head + f"; {cannot} of them could not have reached significance at {alpha:g} with the seeds run, "
        f"whatever the scores: the smallest p-value an exact test can give with so few runs, once "
        f"corrected, is above {alpha:g}" + ("" if which == "none" else ", so no verdict here can be significant") + "."
    )


def perceptron_linear_reading(same: int, both: int) -> str:
    """What the perceptron = linear check on discrete envs shows, as a clause."""
    if both == 0:
        return "no run pair of this configuration tests it"
    if same == both:
        return f"the data bear this out: the two ended identical in all {both} seeds compared"
    return (
        f"yet the two ended identical in only {same} of {both} seeds compared, so the runs differ "
        "in something the argument does not cover, such as floating-point rounding in the two leaf functions"
    )


def single_leaf_reading(counts: Mapping[str, tuple[int, int]]) -> str:
    """Which final trees never split, as a sentence; `counts` maps an env's display name to
    (single-leaf runs, tree runs). A single leaf is its leaf model alone (thesis sec. 2.1):
    a constant, linear or perceptron policy, whose score says nothing about splitting."""
    single = {env: c for env, c in counts.items() if c[0] > 0}
    if not single:
        return "Every final tree has at least one split."
    k, n = sum(c[0] for c in single.values()), sum(c[1] for c in counts.values())
    where = join([rf"{c[0]} of {c[1]} on {texttt(env)}" for env, c in single.items()])
    return (
        f"Of the {n} final trees, {k} {'is' if k == 1 else 'are'} a single leaf that never split ({where}); such a tree is "
        "its leaf's model alone, a constant, linear or perceptron policy, so on those seeds a tree "
        "variant's score is evidence about its leaf model and not about splitting."
    )


def pooled(group: pd.DataFrame) -> str:
    """`` (pooled over 4 experiments that vary init_depth and growth)`` when a label has several."""
    n = group["experiment"].nunique()
    if n < 2:
        return ""
    keys = [f.name for f in dataclasses.fields(TrainConfig) if f.name in group.columns and f.name != "seed"]
    first = group.groupby("experiment")[keys].first()
    varying = [k for k in keys if first[k].astype(str).nunique() > 1]
    what = " that vary " + join([texttt(k) for k in varying]) if varying else ""
    return f" (pooled over {n} experiments{what})"


def label_sentence(e: str, label: str, g: pd.DataFrame, has_threshold: bool) -> str:
    """One model's results on an env, every number a macro of numbers.tex."""
    el = e + label_macro(label)
    text = f"The {textsf(label)} variant{pooled(g)} "
    if has_threshold:
        text += rf"solved \SolvedFrac{el} runs (\SolvedPct{el}); its test scores have "
    else:
        text += "reached test scores with "
    text += (
        rf"an interquartile mean of \IqmTest{el} (\ConfidencePct CI \IqmLo{el} to \IqmHi{el}), "
        rf"a median of \MedianTest{el} and a best of \BestTest{el}"
    )
    if label.startswith(TREE_PREFIX) and "n_nodes" in g.columns:
        text += rf"; its final trees have a median of \MedianNodes{el} nodes"
        if "n_nodes_pruned" in g.columns:
            text += rf" (\MedianNodesPruned{el} once unvisited branches are pruned)"
        if "depth" in g.columns:
            text += rf" and a median depth of \MedianDepth{el}"
        if single_leaf(g).any():
            text += rf"; \SingleLeaf{el} of its \Runs{el} runs ended as a single leaf, with no split"
    if has_threshold and g["solved"].any() and budget.STEPS_TO_SOLVE in g.columns:
        text += (
            rf"; the solved runs needed a median of \MedianStepsToSolve{el} environment steps, "
            "training and validation together"
        )
    return text + "."


def env_sentences(e: str, group: pd.DataFrame, discrete: bool) -> list[str]:
    """The prose of one env's results section, every number a macro of numbers.tex.

    The data decide which sentences are said (a threshold, solved runs, trees and baselines
    to compare, steps counted with validation); the numbers in them are always macros. The
    last, ``\\CurvesAtEnd`` + env, says whether the learning curves had flattened.
    """
    labels = labels_in_order(group["label"])
    has_threshold = not isnan(median(column(group, "solve_threshold")))
    solved = (
        rf"; \Solved{e} of them were solved, reaching the threshold of \SolveThreshold{e}."
        if has_threshold
        else "; the environment defines no solve threshold, so the runs are compared by score alone."
    )
    head = (
        rf"On \EnvName{e}, \Runs{e} runs were trained with seeds \Seeds{e}, taking \RunTime{e} of run time "
        rf"in total{solved} The best run, a \BestTestLabel{e} model with seed \BestTestSeed{e}, scored "
        rf"\BestTest{e} on average over the held-out test episodes."
    )
    if pd.to_numeric(column(group, budget.STEPS), errors="coerce").notna().any():
        limit = median(column(group, "max_env_steps"))
        head += (
            rf" A run took a median of \MedianEnvSteps{e} environment steps, training and validation "
            rf"together (validation alone a median of \MedianValEnvSteps{e})"
            + (rf", for a training budget of \Budget{e}." if not isnan(limit) and limit > 0 else ".")
        )
    out = [head] + [label_sentence(e, label, group[group["label"] == label], has_threshold) for label in labels]
    if any(lab.startswith(TREE_PREFIX) for lab in labels) and any(lab in BASELINES for lab in labels):
        out.append(rf"Over seeds, \Comparison{e}. \MissingBaselines{e}")
    if discrete and {"tree/linear", "tree/perceptron"} <= set(labels):
        out.append(
            r"The action space is discrete, so a perceptron leaf and a linear leaf with the same "
            r"weights pick the same action; \textsf{tree/perceptron} and \textsf{tree/linear} "
            rf"ended identical in \PerceptronSameAsLinear{e} of \PerceptronLinearPairs{e} seeds."
        )
    out.append(rf"\CurvesAtEnd{e}")
    return out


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
    """The opening of an env's growth comparison: what is compared, and where."""
    text = (
        rf"The growth comparison puts \GrowthVariants{e} of the table beside the "
        rf"main tree rows of their models, at the same budget (Table~\ref{{tab:growth-{slug}}}). "
        rf"Among them, \GrowthComparisonGrew{e}."
    )
    if not figure:
        text += " No run of the comparison grew, so its growth figure is left out."
    return text


def curves_at_end(curves: Sequence[tuple[str, str, str, bool]]) -> str:
    """Whether each model's validation curve was still rising when the budget ran out, as one
    sentence; empty when there are no curves.

    `curves` holds (label, gain over the last fifth of the steps, gain over the fifth
    before, still rising) per model, the gains formatted already, from
    tree_es.study.flatness.late_gains.
    """
    if not curves:
        return ""

    def part(rows: Sequence[tuple[str, str, str, bool]], first: bool) -> str:
        one = len(rows) == 1
        noun = ("the validation curve of " if one else "the validation curves of ") if first else ""
        noun = noun or ("that of " if one else "those of ")
        names = join([textsf(label) for label, *_ in rows])
        gains = join([gain for _, gain, _, _ in rows])
        if rows[0][3]:
            before = join([b for _, _, b, _ in rows])
            verb = "was" if one else "were"
            return (
                f"{noun}{names} {verb} still rising (IQM {gains} over the last fifth of the environment "
                f"steps, after {before} over the fifth before)"
            )
        return f"{noun}{names} had flattened (IQM {gains} over the last fifth of the environment steps)"

    rising = [c for c in curves if c[3]]
    flat = [c for c in curves if not c[3]]
    groups = [rows for rows in (rising, flat) if rows]
    text = "At the end of the budget, " + ", and ".join(part(rows, i == 0) for i, rows in enumerate(groups))
    if rising:
        whose = ("its" if len(rising) == 1 else "their") if not flat else "the"
        of = f" of {join([textsf(c[0]) for c in rising])}" if flat else ""
        text += f"; a larger budget might still raise {whose} scores{of}"
    return text + "."
