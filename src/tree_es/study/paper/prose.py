"""Words of the results chapter (thesis ch. 3) that follow the data: verdicts and effects,
comparisons, each environment's results and the reading of the hypothesis (a tree beats the
continuous baselines). The setup's words are in setup_prose.py, growth's and the curves' in
growth_prose.py.

Each function turns numbers (already formatted by tree_es.study.latex) or summary columns into
a clause; tree_es.study.paper.numbers stores the clauses as macros, and
tree_es.study.paper.sections writes the sentences of each environment's section.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from enum import StrEnum

import pandas as pd

from ...config import TrainConfig
from .. import budget
from ..aggregate import OUTCOMES, TREE_PREFIX
from ..primary import successes
from ..significance import Verdict
from ..latex import MISSING, fmt_int, fmt_seeds, fmt_steps, isnan, join, label_macro, tex_escape, textsf, texttt
from .data import as_bool, column, labels_in_order, median, single_leaf

BASELINES = ("linear", "mlp")
BASELINE_NAMES = {"linear": "the linear policy", "mlp": "the MLP"}

VERDICT_PHRASES: dict[Verdict, str] = {
    Verdict.AHEAD: "scored significantly higher than",
    Verdict.BEHIND: "scored significantly lower than",
    Verdict.NOT_SIGNIFICANT: "did not differ significantly from",
    Verdict.UNREACHABLE: "could not, with the runs there are, reach significance against",
    Verdict.NO_DATA: "had no runs to be tested against",
}
"""Verb phrase for "the tree ... the baseline" in a pre-registered comparison
(tree_es.study.primary), one per verdict kind; no other comparison gets a verdict."""


class Effect(StrEnum):
    """How the runs of two models lie, from the probability of improvement and its interval:
    the exploratory comparisons' only reading, never a verdict."""

    ABOVE_ALL = "above all"  # every run of a above every run of b (PoI 1)
    ABOVE = "above"  # the interval lies above one half
    OVERLAP = "overlap"  # the interval holds one half
    BELOW = "below"  # the interval lies below one half
    BELOW_ALL = "below all"  # every run of a below every run of b (PoI 0)
    NONE = "none"  # no runs of one of them


EFFECT_PHRASES: dict[Effect, str] = {
    Effect.ABOVE_ALL: "all scored above every run of",
    Effect.ABOVE: "tended to score above those of",
    Effect.OVERLAP: "overlapped with those of",
    Effect.BELOW: "tended to score below those of",
    Effect.BELOW_ALL: "all scored below every run of",
    Effect.NONE: "had no runs to set beside those of",
}
"""Verb phrase for "the runs of the tree ... the baseline", one per Effect."""


def effect(poi: float, lo: float, hi: float) -> Effect:
    """The Effect of a probability of improvement with its confidence interval."""
    if isnan(poi):
        return Effect.NONE
    if poi == 1.0:
        return Effect.ABOVE_ALL
    if poi == 0.0:
        return Effect.BELOW_ALL
    if lo > 0.5:
        return Effect.ABOVE
    if hi < 0.5:
        return Effect.BELOW
    return Effect.OVERLAP


READINGS = {
    "support": "in the direction the hypothesis predicts",
    "against": "against the direction the hypothesis predicts",
    "open": "in no direction these runs make clear",
    "none": "so this environment says nothing about the hypothesis",
}
"""How an env's effects lie against the hypothesis (a tree beats the continuous baselines);
a direction, not a verdict."""


def comparison(e: str, tree: str | None, effects: Mapping[str, Effect], m: Mapping[str, str]) -> tuple[str, str]:
    """How the best tree's runs lie against each baseline that ran, in words: (effects, IQM scores).

    Exploratory: the probability of improvement and its interval, no test and no verdict. Only
    baselines with runs on the env are named; the text holds the numbers themselves (already
    formatted from the data), so a macro that holds it can stand anywhere.
    """
    if tree is None:
        return "no tree variant ran on this environment", "no tree variant ran"
    ran = [b for b in BASELINES if effects.get(b, Effect.NONE) is not Effect.NONE]
    head = f"the runs of the best tree variant, {textsf(tree)},"
    if not ran:
        return (
            f"the best tree variant, {textsf(tree)}, had no continuous baseline to be set beside",
            f"the best tree variant reached {m[f'BestTreeIqm{e}']}",
        )
    parts = []
    for b in ran:
        i = label_macro(b)
        parts.append(
            f"{EFFECT_PHRASES[effects[b]]} {BASELINE_NAMES[b]} (probability of improvement "
            f"{m[f'TreeVs{i}Poi{e}']}, {m['ConfidencePct']} CI {m[f'TreeVs{i}PoiLo{e}']} "
            f"to {m[f'TreeVs{i}PoiHi{e}']})"
        )
    scores = [f"the best tree variant reached {m[f'BestTreeIqm{e}']}"]
    scores += [f"{BASELINE_NAMES[b]} {m[f'IqmTest{e}{label_macro(b)}']}" for b in ran]
    return head + " " + join(parts), join(scores)


def reading(effects: Mapping[str, Effect]) -> str:
    """Key of READINGS from how the best tree's runs lie against each baseline."""
    found = [k for k in effects.values() if k is not Effect.NONE]
    if not found:
        return "none"
    if any(k in (Effect.BELOW, Effect.BELOW_ALL) for k in found):
        return "against"
    if all(k in (Effect.ABOVE, Effect.ABOVE_ALL) for k in found):
        return "support"
    return "open"


def trees_below_baselines(names: Sequence[str], baselines: Sequence[str]) -> str:
    """A sentence naming the tree variants whose every run scored below every run of every
    baseline (LaTeX names), as evidence against the hypothesis; empty when there are none."""
    if not names or not baselines:
        return ""
    which = join([BASELINE_NAMES[b] for b in baselines])
    every = "every run of both baselines" if len(baselines) == 2 else f"every run of {which}"
    return (
        f"Every run of {join(list(names))} scored below {every} (probability of improvement 0.00): "
        "on this environment these trees are evidence against the hypothesis, not for it."
    )


def exploratory_reading(counts: Mapping[str, Mapping[Effect, int]], checks: int) -> str:
    """The discussion's exploratory sentence per baseline: on how many environments the best
    tree's runs lay above, overlapped or lay below the baseline's. `counts` maps a baseline to
    the number of environments per Effect value (sanity checks already left out); `checks`
    is the number of sanity-check environments left out."""
    parts = []
    for b in BASELINES:
        c = counts.get(b, {})
        n = sum(v for k, v in c.items() if k != Effect.NONE)
        if n == 0:
            continue
        above = c.get(Effect.ABOVE_ALL, 0) + c.get(Effect.ABOVE, 0)
        below = c.get(Effect.BELOW_ALL, 0) + c.get(Effect.BELOW, 0)
        overlap = c.get(Effect.OVERLAP, 0)
        where = "environment" if n == 1 else "environments"
        parts.append(
            f"against {BASELINE_NAMES[b]}, on {n} {where}, the best tree's runs lay above its runs on "
            f"{above}, overlapped with them on {overlap} and lay below them on {below}"
        )
    if not parts:
        return "No environment has runs of both a tree and a continuous baseline."
    left = f" ({checks} sanity-check environment{'s' if checks != 1 else ''} left out)" if checks else ""
    return "In the exploratory comparisons" + left + ", " + "; ".join(parts) + "."


def primary_reading(tests: pd.DataFrame, listed: int, alpha: float) -> str:
    """What the pre-registered primary family found: not registered yet, or per test the
    tree against its baseline in one phrase per verdict kind (`VERDICT_PHRASES`).

    `tests` is tree_es.study.primary.family_tests (registered comparisons only), `listed` the
    number of comparisons the family file lists."""
    if tests.empty:
        return (
            "The primary family of comparisons is not yet registered "
            f"({listed} comparison{'s are' if listed != 1 else ' is'} listed, none fixed), so this chapter "
            "prints no verdict on the hypothesis: every comparison it reports is exploratory, an effect "
            "size with its interval."
        )
    k = len(tests)
    found = [
        f"on {tex_escape(str(r['env']))} the tree {VERDICT_PHRASES[Verdict(r['verdict'])]} its baseline"
        for _, r in tests.iterrows()
    ]
    tested = (
        "tested at level"
        if listed == 1
        else f"tested with Holm's correction over the {listed} the family lists at level"
    )
    head = "The one pre-registered primary comparison" if k == 1 else f"Of the {k} pre-registered primary comparisons"
    return f"{head}, {tested} {alpha:g} (Table~\\ref{{tab:primary}}): " + join(found) + "."


def hypothesis(tests: pd.DataFrame) -> str:
    """One clause on the hypothesis from the primary family, read by the direction each
    comparison predicts: a one-sided test (alternative greater) is a task where the hypothesis
    predicts the tree ahead, so only a significant lead supports it; a two-sided test is the
    continuous control, where it predicts no advantage, so a significant difference either way
    is a finding it does not predict (a tree ahead there says the lead is not the task's
    discontinuity). Tests without runs are left out."""
    if tests.empty:
        return "the chapter does not judge the hypothesis until its primary comparisons are registered"
    tests = tests[[Verdict(v) is not Verdict.NO_DATA for v in tests["verdict"]]]
    if tests.empty:
        return "the chapter does not judge the hypothesis until its primary comparisons have runs"
    directed = tests[tests["alternative"] != "two-sided"]
    control = tests[tests["alternative"] == "two-sided"]
    parts = []
    if not directed.empty:
        ahead = [
            tex_escape(str(e)) for e, v in zip(directed["env"], directed["verdict"]) if Verdict(v) is Verdict.AHEAD
        ]
        n = len(directed)
        if len(ahead) == n:
            parts.append(
                f"the tree is significantly ahead on {'the' if n == 1 else 'all'} {_tasks(n)} where the hypothesis predicts it"
            )
        elif ahead:
            parts.append(
                f"the tree is significantly ahead on {len(ahead)} of the {n} tasks where the hypothesis predicts it "
                f"({join(ahead)}), and not on the others"
            )
        else:
            parts.append(
                f"the tree is not significantly ahead on {'the' if n == 1 else 'any of the'} {_tasks(n)} where the hypothesis predicts it"
            )
    for _, r in control.iterrows():
        env, kind = tex_escape(str(r["env"])), Verdict(r["verdict"])
        if kind in (Verdict.AHEAD, Verdict.BEHIND):
            way = "ahead" if kind is Verdict.AHEAD else "behind"
            meaning = (
                "so on this task the trees' lead is not explained by a discontinuous task"
                if kind is Verdict.AHEAD
                else "which fits the hypothesis's account that a continuous model suits a continuous task"
            )
            parts.append(
                f"on {env}, the continuous control where it predicts no advantage, the tree is significantly {way}, "
                + meaning
            )
        else:
            parts.append(
                f"on {env}, the continuous control where it predicts no advantage, the tree is not significantly different"
            )
    return "; ".join(parts)


def _tasks(n: int) -> str:
    return "task" if n == 1 else f"{n} tasks"


def demo_reading(table: str, trained: Sequence[str], experiments: int) -> str:
    """The setup's sentence on the runs this config trained (`trained`, experiments of
    `table`) among the `experiments` the chapter reports; empty when it trained all of them
    (a config that retrains the whole study) or none."""
    if not trained or len(trained) == experiments:
        return ""
    names = join([texttt(n) for n in trained])
    return (
        f"The runs of {names} were trained by the configuration that built this chapter, as a "
        f"demonstration of the pipeline ({texttt(table)}); they are exploratory. "
        "Every other run was trained once for this chapter and ships with the project."
    )


def sanity_checks_reading(names: Sequence[str]) -> str:
    """The discussion's sentence on the environments the config marks as sanity checks (LaTeX names)."""
    if not names:
        return ""
    are = "is a sanity check" if len(names) == 1 else "are sanity checks"
    return (
        f"{join(list(names))} {are} of the pipeline (Section~\\ref{{sec:setup}}): "
        f"{'its results stand' if len(names) == 1 else 'their results stand'} in the tables, "
        "but they are left out of these counts and of the across-environment aggregate."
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


def single_leaf_reading(counts: Mapping[str, tuple[int, int, int]]) -> str:
    """Which final models are a single leaf, as a sentence; `counts` maps an env's display name
    to (final models that are one leaf, of them runs whose tree grew, tree runs). A single leaf is
    its leaf model alone (thesis sec. 2.1): a constant, linear or perceptron policy, whose score
    says nothing about splitting. A run whose tree grew can still end with one leaf, when no
    grown tree beat the one-leaf incumbent on the validation episodes."""
    single = {env: c for env, c in counts.items() if c[0] > 0}
    if not single:
        return "Every final tree has at least one split."
    k, n = sum(c[0] for c in single.values()), sum(c[2] for c in counts.values())
    grew = sum(c[1] for c in single.values())
    where = join([rf"{c[0]} of {c[2]} on {texttt(env)}" for env, c in single.items()])
    text = f"Of the {n} final trees, {k} {'is' if k == 1 else 'are'} a single leaf ({where})"
    if grew == k:
        text += (
            "; in each of these runs the tree grew, but no grown tree beat the one-leaf incumbent on the "
            "validation episodes, so the run kept it"
        )
    elif grew:
        text += (
            f"; in {grew} of these runs the tree grew, but no grown tree beat the one-leaf incumbent on the "
            "validation episodes, and in the others it never grew"
        )
    else:
        text += "; these trees never grew"
    return text + (
        ". Such a tree is its leaf's model alone, a constant, linear or perceptron policy, so on those "
        "seeds a tree variant's score is evidence about its leaf model and not about splitting."
    )


SETTING_NAMES = {
    "init_depth": "initial depth",
    "growth": "growth mode",
    "stagnation": "stagnation signal",
    "patience": "patience",
    "growth_restart": "restart after a growth",
    "max_nodes": "node limit",
    "popsize": "population size",
    "sigma0": "initial step size",
    "max_env_steps": "budget",
    "obs_scaling": "observation scaling",
}
"""Settings named in words where the prose names them (others by their field's name, spaced)."""


def setting_name(key: str) -> str:
    """A config field as the prose names it: words, not the key."""
    return SETTING_NAMES.get(key, key.replace("_", " "))


def pooled(group: pd.DataFrame) -> str:
    """`` (pooled over 4 experiments that vary the initial depth and the growth mode)`` when a label has several."""
    n = group["experiment"].nunique()
    if n < 2:
        return ""
    keys = [f.name for f in dataclasses.fields(TrainConfig) if f.name in group.columns and f.name != "seed"]
    first = group.groupby("experiment")[keys].first()
    varying = [k for k in keys if first[k].astype(str).nunique() > 1]
    what = " that vary " + join([f"the {setting_name(k)}" for k in varying]) if varying else ""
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
        single = single_leaf(g)
        if single.any():
            grew = single & (pd.to_numeric(column(g, "growths"), errors="coerce").fillna(0) > 0).to_numpy()
            text += rf"; the final model of \SingleLeaf{el} of its \Runs{el} runs is a single leaf"
            if grew[single].all():
                text += ", kept because no grown tree beat it on the validation episodes"
            elif not grew.any():
                text += ", a tree that never grew"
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
    if has_outcomes(group):
        out.append(rf"\Outcomes{e}")
    out.append(rf"\CurvesAtEnd{e}")
    return out


OUTCOME_COLUMNS = tuple(f"test_{kind}" for kind in OUTCOMES)


def has_outcomes(group: pd.DataFrame) -> bool:
    """Whether some run of the env records what its test episodes did (walkers)."""
    return set(OUTCOME_COLUMNS) <= set(group.columns) and group[list(OUTCOME_COLUMNS)].notna().any(axis=None)


def outcomes_sentence(group: pd.DataFrame) -> str:
    """What the test episodes of each model did on a walker, summed over its runs: how many
    finished the course, walked past a tenth of it to the time limit, stood or fell, how many
    runs walk by the pre-registered rule (tree_es.study.primary.successes), and how many runs
    ended on generation 1's incumbent. Empty for envs whose episodes are not watched."""
    if not has_outcomes(group):
        return ""
    parts = []
    for label in labels_in_order(group["label"]):
        g = group[group["label"] == label]
        g = g[g[list(OUTCOME_COLUMNS)].notna().all(axis=1)]
        if g.empty:
            continue
        n = {c.removeprefix("test_"): int(pd.to_numeric(g[c]).sum()) for c in OUTCOME_COLUMNS}
        walks = int(successes(g, "walks").sum())
        first = int((pd.to_numeric(column(g, "incumbent_generation"), errors="coerce") == 1).sum())
        kept = f"; {first} kept generation 1's model" if first else ""
        parts.append(
            f"{textsf(label)} finished {n['finish']}, walked {n['walk']}, stood {n['stand']} and fell "
            f"{n['fall']} of {sum(n.values())} ({walks} of {len(g)} runs walk{kept})"
        )
    if not parts:
        return ""
    return (
        "Summed over each model's runs, the test episodes went as follows: " + "; ".join(parts) + ". A run "
        "walks when its test mean is above 0 and at least half of its episodes finish or walk past a tenth "
        "of the course."
    )
