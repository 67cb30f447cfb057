"""The chapter's comparisons as LaTeX macros: each tree against each baseline per environment
(exploratory: the probability of improvement and its interval, in words by `prose.Effect`), the
reading across environments, and the pre-registered primary family (tree_es.study.primary).
Part of `numbers.compute_numbers`; see its docstring.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import pandas as pd

from .. import primary
from ..aggregate import TREE_PREFIX
from ..latex import MISSING, fmt_number, label_macro, textsf
from . import prose
from .data import column, labels_in_order, median, numeric, single_leaf, tree_runs
from .prose import BASELINE_NAMES, BASELINES, EFFECT_PHRASES, READINGS, Effect, effect

Macros = dict[str, str]


def best_tree_label(env: str, summaries: pd.DataFrame) -> str | None:
    """The tree label with the highest IQM test score on an env (ties: the thesis's order)."""
    rows = summaries[(summaries["env"] == env) & summaries["label"].str.startswith(TREE_PREFIX)]
    rows = rows.dropna(subset=["iqm"])
    if rows.empty:
        return None
    order = {lab: i for i, lab in enumerate(labels_in_order(rows["label"]))}
    rows = rows.assign(_o=rows["label"].map(order)).sort_values(["iqm", "_o"], ascending=[False, True])
    return str(rows["label"].iloc[0])


def perceptron_matches_linear(group: pd.DataFrame) -> tuple[int, int]:
    """(seeds where tree/perceptron and tree/linear ended equal, seeds both ran).

    Equal means the same test score, env steps and generations: on a Discrete action space
    the action is the argmax of the leaf's outputs, and a sigmoid is monotone, so a
    perceptron leaf picks the action a linear leaf with the same weights picks, and the
    two runs (same seed, same initial weights) coincide generation by generation.
    """
    import dataclasses

    from ...config import TrainConfig

    cols = [c for c in ("test_mean", "env_steps", "generations") if c in group.columns]
    # Pair runs whose whole config but the leaf agrees (an ablation may vary other fields).
    keys = [f.name for f in dataclasses.fields(TrainConfig) if f.name not in ("leaf", "seed")]
    keys = [k for k in keys if k in group.columns] + ["seed"]
    pairs = group[group["label"] == "tree/perceptron"][keys + cols].merge(
        group[group["label"] == "tree/linear"][keys + cols], on=keys, suffixes=("_p", "_l")
    )
    same = pairs[[f"{c}_p" for c in cols]].to_numpy() == pairs[[f"{c}_l" for c in cols]].to_numpy()
    return int(same.all(axis=1).sum()), len(pairs)


def comparison_macros(
    e: str, env: str, m: Mapping[str, str], summaries: pd.DataFrame, improvements: pd.DataFrame
) -> tuple[Macros, dict[str, Effect]]:
    """P(improvement) of every tree/baseline pair on an env with its Effect in words, and the best
    tree against each baseline; also returns the Effect per baseline. Exploratory: no test."""
    out: Macros = {}
    rows = improvements[improvements["env"] == env]
    below: dict[str, list[str]] = {}
    for r in rows.itertuples():
        pair = f"{e}{label_macro(r.label_x)}Vs{label_macro(r.label_y)}"
        kind = effect(r.poi, r.poi_lo, r.poi_hi)
        out.update(
            {
                f"Poi{pair}": fmt_number(r.poi, 2),
                f"PoiLo{pair}": fmt_number(r.poi_lo, 2),
                f"PoiHi{pair}": fmt_number(r.poi_hi, 2),
                f"Effect{pair}": EFFECT_PHRASES[kind],
            }
        )
        below.setdefault(str(r.label_x), []).append(str(r.label_y) if kind is Effect.BELOW_ALL else "")
    ran = [b for b in BASELINES if (rows["label_y"] == b).any()]
    losers = [textsf(t) for t, bs in below.items() if ran and sorted(bs) == sorted(ran)]
    out[f"TreesBelowBaselines{e}"] = prose.trees_below_baselines(losers, ran)
    tree = best_tree_label(env, summaries)
    tree_row = summaries[(summaries["env"] == env) & (summaries["label"] == tree)]
    out[f"BestTree{e}"] = textsf(tree) if tree else MISSING
    out[f"BestTreeIqm{e}"] = fmt_number(tree_row["iqm"].iloc[0] if len(tree_row) else math.nan, 1)
    for base in BASELINES:  # always defined, so the discussion may name them
        out.setdefault(f"IqmTest{e}{label_macro(base)}", m.get(f"IqmTest{e}{label_macro(base)}", MISSING))
    effects: dict[str, Effect] = {}
    for base in BASELINES:
        r = rows[(rows["label_x"] == tree) & (rows["label_y"] == base)]
        lo, hi, poi = (r["poi_lo"].iloc[0], r["poi_hi"].iloc[0], r["poi"].iloc[0]) if len(r) else (math.nan,) * 3
        effects[base] = effect(poi, lo, hi)
        b = label_macro(base)
        out.update(
            {
                f"TreeVs{b}Effect{e}": EFFECT_PHRASES[effects[base]],
                f"TreeVs{b}Poi{e}": fmt_number(poi, 2),
                f"TreeVs{b}PoiLo{e}": fmt_number(lo, 2),
                f"TreeVs{b}PoiHi{e}": fmt_number(hi, 2),
            }
        )
    out[f"Comparison{e}"], out[f"IqmComparison{e}"] = prose.comparison(e, tree, effects, {**m, **out})
    absent = [BASELINE_NAMES[b].removeprefix("the ") for b in BASELINES if effects[b] is Effect.NONE]
    out[f"MissingBaselines{e}"] = (
        f"No run of the {' or the '.join(absent)} was made on this environment." if tree and absent else ""
    )
    out[f"HypothesisReading{e}"] = READINGS[prose.reading(effects)]
    return out, effects


def across_macros(
    frame: pd.DataFrame, discrete: list[str], effects: Mapping[str, Mapping[str, Effect]], checks: int
) -> Macros:
    """Trees overall, the perceptron = linear check over discrete envs, and the exploratory
    reading across environments (`effects`: sanity checks left out, `checks` of them)."""
    trees = tree_runs(frame)
    m = {
        "MedianNodesTrees": fmt_number(median(column(trees, "n_nodes")), 0),
        "MaxNodesTrees": fmt_number(numeric(column(trees, "n_nodes")).max(), 0),
    }
    m["SingleLeafReading"] = prose.single_leaf_reading(single_leaf_counts(trees))
    pairs = [perceptron_matches_linear(frame[frame["env_key"] == env]) for env in discrete]
    same, both = sum(p[0] for p in pairs), sum(p[1] for p in pairs)
    m.update(
        {
            "PerceptronSameAsLinear": str(same),
            "PerceptronLinearPairs": str(both),
            "PerceptronLinearReading": prose.perceptron_linear_reading(same, both),
        }
    )
    counts = {b: {k: sum(1 for keys in effects.values() if keys[b] is k) for k in Effect} for b in BASELINES}
    for base in BASELINES:
        m[f"NumEnvsWith{label_macro(base)}"] = str(
            frame.groupby("env_key")["label"].apply(lambda x, base=base: base in set(x)).sum()
        )
    m["ExploratoryReading"] = prose.exploratory_reading(counts, checks)
    return m


def single_leaf_counts(trees: pd.DataFrame) -> dict[str, tuple[int, int, int]]:
    """Per env (display name): (final models that are one leaf, of them runs whose tree grew, tree runs)."""
    single, envs = single_leaf(trees), trees["env_key"].to_numpy()
    grew = (pd.to_numeric(column(trees, "growths"), errors="coerce").fillna(0) > 0).to_numpy()
    return {
        env: (int(single[envs == env].sum()), int((single & grew)[envs == env].sum()), int((envs == env).sum()))
        for env in pd.unique(envs)
    }


def primary_macros(frame: pd.DataFrame, family: primary.Family, seed: int) -> Macros:
    """The pre-registered primary family: how many comparisons it lists and registers, and its reading."""
    tests = primary.family_tests(frame.assign(env=frame["env"].astype(str)), family, seed)
    return {
        "NumPrimaryListed": str(len(family.comparisons)),
        "NumPrimary": str(len(family.registered)),
        "PrimaryAlpha": f"{family.alpha:g}",
        "PrimaryReading": prose.primary_reading(tests, len(family.comparisons), family.alpha),
        "HypothesisVerdict": prose.hypothesis(tests),
    }
