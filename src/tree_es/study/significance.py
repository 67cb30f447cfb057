"""Significance tests for a few seeds per model (thesis ch. 3: is a tree better than a continuous model?).

With 3 to 10 runs per model, bootstrap intervals cannot vary enough to mean much (with 3 vs 3
every run of one model can beat every run of the other in every resample). This module
uses tests whose p-values are exact at any sample size:

- the permutation test (Fisher 1935; Good, "Permutation, Parametric and Bootstrap Tests of
  Hypotheses", 2005) of the difference of means, or of the Mann-Whitney U statistic, over
  all C(n + m, n) ways of splitting the pooled runs into groups of n and m when there are at
  most `max_exact` of them, else over a seeded Monte Carlo sample of splits with the p-value
  (1 + hits) / (1 + draws) (Phipson & Smyth 2010, "Permutation p-values should never be
  zero"), which is itself a valid p-value;
- the Holm-Bonferroni step-down correction over the family of comparisons made
  (Holm 1979, "A simple sequentially rejective multiple test procedure");
- effect sizes: the difference of means, Cliff's delta (Cliff 1993) and the probability of
  improvement P(X > Y) + P(X = Y) / 2 (= (delta + 1) / 2), all exact values;
- the smallest p-value a test can reach with n vs m runs, 1 / C(n + m, n) one-sided (two
  such splits two-sided), and the best case after Holm: whether the seeds *can* decide.

`compare` turns a per-run table (summary.csv: env, label, seed, test_mean) into one row per
comparison with a `Verdict` on the hypothesis "model a scores higher than model b", Holm's
correction over the comparisons of the call: the chapter calls it on the pre-registered
primary family only (tree_es.study.primary); every other comparison is reported by its
effect sizes alone.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike

ALTERNATIVES = ("greater", "less", "two-sided")
"""greater: a scores higher than b; less: lower; two-sided: either."""

STATISTICS = ("mean", "u")
"""mean: difference of means; u: Mann-Whitney U of a over b (ties count 1/2)."""

MAX_EXACT = 200_000
"""Enumerate every split up to this many (C(20, 10) = 184,756 fits: 10 vs 10 seeds)."""

MONTE_CARLO = 100_000
"""Random splits drawn when enumeration is too large."""


class Verdict(StrEnum):
    """The outcome of one confirmatory test of "a scores higher than b" (`compare`).

    A verdict says which way a test came out, not what it means for the hypothesis: that
    depends on the direction the comparison predicts (tree_es.study.paper.prose.hypothesis).
    The prose has one phrase per kind (tree_es.study.paper.prose.VERDICT_PHRASES); the value
    is what the CSV and table cells show.
    """

    AHEAD = "tree ahead"  # significant after Holm, a (the tree) ahead
    BEHIND = "tree behind"  # significant after Holm, a (the tree) behind
    NOT_SIGNIFICANT = "not significant"  # could have been significant with these seeds, was not
    UNREACHABLE = "unreachable"  # no outcome of these seeds could be significant after Holm
    NO_DATA = "no data"  # an arm has no run


COMPARE_COLUMNS = [
    "env",
    "a",
    "b",
    "n_a",
    "n_b",
    "mean_a",
    "mean_b",
    "diff",
    "cliffs_delta",
    "poi",
    "statistic",
    "alternative",
    "p",
    "exact",
    "n_splits",
    "p_holm",
    "min_p",
    "min_p_holm",
    "verdict",
]

BASELINES = ("linear", "mlp")
"""Labels of the continuous baselines every tree variant is compared with."""


@dataclass(frozen=True)
class TestResult:
    """One permutation test: the observed statistic, its p-value and how it was computed."""

    statistic: float
    p: float
    exact: bool  # True: every split enumerated; False: Monte Carlo
    n_splits: int  # splits enumerated or drawn


def _finite(x: ArrayLike) -> np.ndarray:
    x = np.asarray(x, dtype=float).ravel()
    return x[~np.isnan(x)]


def _check_alternative(alternative: str) -> None:
    if alternative not in ALTERNATIVES:
        raise ValueError(f"alternative: {alternative!r} is not one of {', '.join(ALTERNATIVES)}")


def _splits(n: int, m: int, max_exact: int, draws: int, seed: int) -> tuple[np.ndarray, bool]:
    """Boolean masks (splits, n + m): True for the members of group a; every split or a sample.

    The first row is always the observed split (a = the first n pooled values).
    """
    total = n + m
    observed = np.zeros((1, total), dtype=bool)
    observed[0, :n] = True
    if math.comb(total, n) <= max_exact:
        idx = np.fromiter(
            itertools.chain.from_iterable(itertools.combinations(range(total), n)),
            dtype=np.intp,
            count=math.comb(total, n) * n,
        ).reshape(-1, n)
        masks = np.zeros((idx.shape[0], total), dtype=bool)
        np.put_along_axis(masks, idx, True, axis=1)
        return masks, True  # the observed split is among them (the first combination)
    rng = np.random.default_rng(seed)
    keys = rng.random((draws, total))
    masks = np.zeros((draws, total), dtype=bool)
    np.put_along_axis(masks, np.argsort(keys, axis=1)[:, :n], True, axis=1)
    return np.vstack([observed, masks]), False


def _statistic(pooled: np.ndarray, masks: np.ndarray, n: int, m: int, statistic: str) -> np.ndarray:
    """The statistic of group a over group b for every split (rows of `masks`)."""
    if statistic == "mean":
        sum_a = masks @ pooled
        return sum_a / n - (pooled.sum() - sum_a) / m
    # U of a = sum of a's midranks - n (n + 1) / 2: ties count one half, as in Mann-Whitney
    from scipy.stats import rankdata

    ranks = rankdata(pooled)
    return masks @ ranks - n * (n + 1) / 2


def permutation_test(
    a: ArrayLike,
    b: ArrayLike,
    alternative: str = "greater",
    statistic: str = "mean",
    max_exact: int = MAX_EXACT,
    draws: int = MONTE_CARLO,
    seed: int = 0,
) -> TestResult:
    """Permutation test of "a scores higher than b" (greater), lower (less) or either.

    The statistic is the difference of means (mean) or the Mann-Whitney U of a (u). Every
    split of the pooled runs is enumerated when there are at most `max_exact`; else `draws`
    random splits (seeded) give p = (1 + hits) / (1 + draws). The two-sided test counts
    splits at least as far from the splits' mean statistic as the observed one. NaNs dropped.
    """
    _check_alternative(alternative)
    if statistic not in STATISTICS:
        raise ValueError(f"statistic: {statistic!r} is not one of {', '.join(STATISTICS)}")
    a, b = _finite(a), _finite(b)
    n, m = a.size, b.size
    if n == 0 or m == 0:
        return TestResult(math.nan, math.nan, True, 0)
    pooled = np.concatenate([a, b])
    masks, exact = _splits(n, m, max_exact, draws, seed)
    values = _statistic(pooled, masks, n, m, statistic)
    observed = values[0]
    # a tolerance so that equal statistics computed by different sums count as equal
    tol = 1e-9 * max(1.0, float(np.max(np.abs(values))))
    if alternative == "greater":
        hits = values >= observed - tol
    elif alternative == "less":
        hits = values <= observed + tol
    else:
        centre = n * m / 2 if statistic == "u" else 0.0  # the statistic's mean over all splits
        hits = np.abs(values - centre) >= abs(observed - centre) - tol
    if exact:
        return TestResult(float(observed), float(hits.mean()), True, int(values.size))
    # row 0 is the observed split, always a hit: Phipson & Smyth's (1 + hits) / (1 + draws)
    draws_hit = int(hits[1:].sum())
    return TestResult(float(observed), (1 + draws_hit) / (1 + draws), False, draws)


def min_p_value(n: int, m: int, alternative: str = "greater", statistic: str = "mean") -> float:
    """The smallest p-value an exact permutation test can give with n vs m runs (a lower bound).

    One-sided it is 1 / C(n + m, n): at best only the observed split is as extreme (3 vs 3:
    1/20 = 0.05; 5 vs 5: 1/252). Two-sided, the mirror split is always as extreme for the
    U statistic and for the difference of means when n = m: 2 / C(n + m, n). For the
    difference of means with n != m the mirror may be less extreme, so the bound is 1 / C.
    """
    _check_alternative(alternative)
    if n < 1 or m < 1:
        return math.nan
    mirror = alternative == "two-sided" and (statistic == "u" or n == m)
    return min(1.0, (2 if mirror else 1) / math.comb(n + m, n))


def holm(p: ArrayLike) -> np.ndarray:
    """Holm-Bonferroni adjusted p-values (step-down), in the input's order; NaNs stay NaN.

    Sorted ascending, the i-th of k p-values (i from 1) becomes max over j <= i of
    min(1, (k - j + 1) p_(j)); reject where the adjusted p <= alpha. NaNs do not count in k.
    """
    p = np.asarray(p, dtype=float)
    out = np.full(p.shape, np.nan)
    ok = ~np.isnan(p)
    q = p[ok]
    k = q.size
    if k == 0:
        return out
    order = np.argsort(q, kind="stable")
    adjusted = np.minimum(1.0, np.maximum.accumulate((k - np.arange(k)) * q[order]))
    back = np.empty(k)
    back[order] = adjusted
    out[ok] = back
    return out


def cliffs_delta(a: ArrayLike, b: ArrayLike) -> float:
    """Cliff's delta: (#(a_i > b_j) - #(a_i < b_j)) / (n m), in [-1, 1]; NaN if a side is empty."""
    a, b = _finite(a), _finite(b)
    if not (a.size and b.size):
        return math.nan
    diff = a[:, None] - b[None, :]
    return float(((diff > 0).sum() - (diff < 0).sum()) / diff.size)


def probability_of_improvement(a: ArrayLike, b: ArrayLike) -> float:
    """P(a > b) + P(a = b) / 2 over all pairs of runs, exactly: (Cliff's delta + 1) / 2."""
    d = cliffs_delta(a, b)
    return (d + 1) / 2 if not math.isnan(d) else math.nan


def min_seeds(k: int, alpha: float = 0.05, alternative: str = "greater", most: int = 50) -> int:
    """Smallest n such that n vs n runs can pass Holm over k such comparisons at `alpha`.

    The best case is every comparison at its smallest p: Holm then multiplies it by k.
    E.g. k = 8, one-sided, alpha = 0.05: n = 5 (8 / 252 = 0.032), while n = 4 gives 8 / 70.
    """
    for n in range(1, most + 1):
        if k * min_p_value(n, n, alternative) <= alpha:
            return n
    raise ValueError(f"more than {most} seeds per model needed for {k} comparisons at alpha {alpha}")


def default_comparisons(
    summary: pd.DataFrame,
    baselines: Sequence[str] = BASELINES,
    env_column: str = "env",
    group_column: str = "label",
) -> list[tuple[str, str, str]]:
    """(env, a, b) for every tree variant (label tree/...) against every baseline that ran."""
    out = []
    for env, group in summary.groupby(env_column, sort=False):
        labels = list(dict.fromkeys(group[group_column].astype(str)))
        trees = [lab for lab in labels if lab.startswith("tree/")]
        out += [(str(env), t, base) for t in trees for base in baselines if base in labels]
    return out


def verdict(diff: float, p_holm: float, min_p_holm: float, alternative: str, alpha: float) -> Verdict:
    """The verdict of one test from its Holm-adjusted p and the best case the seeds allow."""
    if math.isnan(p_holm):
        return Verdict.NO_DATA
    if p_holm <= alpha:
        if alternative == "greater" or (alternative == "two-sided" and diff > 0):
            return Verdict.AHEAD
        return Verdict.BEHIND
    if min_p_holm > alpha:
        return Verdict.UNREACHABLE
    return Verdict.NOT_SIGNIFICANT


def _comparison_row(a: np.ndarray, b: np.ndarray, test: TestResult, alternative: str, statistic: str) -> dict[str, Any]:
    """One comparison's sizes, means, effect sizes and test (`permutation_test`'s result), Holm aside."""
    mean_a = float(a.mean()) if a.size else math.nan
    mean_b = float(b.mean()) if b.size else math.nan
    return {
        "n_a": a.size,
        "n_b": b.size,
        "mean_a": mean_a,
        "mean_b": mean_b,
        "diff": mean_a - mean_b,
        "cliffs_delta": cliffs_delta(a, b),
        "poi": probability_of_improvement(a, b),
        "statistic": statistic,
        "alternative": alternative,
        "p": test.p,
        "exact": test.exact,
        "n_splits": test.n_splits,
        "min_p": min_p_value(a.size, b.size, alternative, statistic),
    }


def compare(
    summary: pd.DataFrame,
    comparisons: Sequence[tuple[str, str, str]] | None = None,
    score: str = "test_mean",
    env_column: str = "env",
    group_column: str = "label",
    alternative: str = "two-sided",
    statistic: str = "mean",
    alpha: float = 0.05,
    max_exact: int = MAX_EXACT,
    draws: int = MONTE_CARLO,
    seed: int = 0,
) -> pd.DataFrame:
    """One row per comparison (env, a, b): effect sizes, exact p, Holm over all rows, verdict.

    `summary` has one row per run with columns `env_column`, label, seed and `score`
    (results/summary.csv; pass env_column="env_key" to tell apart envs that differ only in
    env_kwargs, and group_column="experiment" where several experiments of an env share a
    label, as in a sweep). `comparisons` defaults to every tree variant against linear and mlp per
    env. The Holm family is every comparison of the call. `min_p_holm` is the best case:
    Holm over every comparison's smallest reachable p; above alpha, no outcome of these
    seeds could pass, and the verdict says so. Verdicts are for "a scores higher than b".
    """
    _check_alternative(alternative)
    if not 0 < alpha < 1:
        raise ValueError(f"alpha must be in (0, 1), got {alpha!r}")
    missing = [c for c in dict.fromkeys((env_column, group_column, score)) if c not in summary.columns]
    if missing:
        raise KeyError(f"summary has no column(s) {missing}; it has {list(summary.columns)}")
    if comparisons is None:
        comparisons = default_comparisons(summary, env_column=env_column, group_column=group_column)
    frame = summary.assign(_env=summary[env_column].astype(str), _group=summary[group_column].astype(str))
    rows = []
    for env, la, lb in comparisons:
        group = frame[frame["_env"] == str(env)]
        a = _finite(group.loc[group["_group"] == str(la), score])
        b = _finite(group.loc[group["_group"] == str(lb), score])
        test = permutation_test(a, b, alternative, statistic, max_exact, draws, seed)
        rows.append({"env": env, "a": la, "b": lb, **_comparison_row(a, b, test, alternative, statistic)})
    out = pd.DataFrame(rows, columns=[c for c in COMPARE_COLUMNS if c not in ("p_holm", "min_p_holm", "verdict")])
    out["p_holm"] = holm(out["p"].to_numpy())
    out["min_p_holm"] = holm(out["min_p"].to_numpy())
    out["verdict"] = [
        verdict(d, ph, mph, alternative, alpha) for d, ph, mph in zip(out["diff"], out["p_holm"], out["min_p_holm"])
    ]
    return out[COMPARE_COLUMNS].astype({"n_a": int, "n_b": int, "n_splits": int})


def verdict_sentence(row: pd.Series | dict, alpha: float = 0.05) -> str:
    """One plain sentence for a row of `compare`, with its numbers (no LaTeX)."""
    r = dict(row)
    sided = {"greater": "one-sided", "less": "one-sided", "two-sided": "two-sided"}[r["alternative"]]
    head = (
        f"{r['a']} vs {r['b']} on {r['env']} ({r['n_a']} vs {r['n_b']} seeds): difference of means "
        f"{r['diff']:.1f}, Cliff's delta {r['cliffs_delta']:.2f}, {sided} exact p = {r['p']:.3g}, "
        f"Holm-corrected {r['p_holm']:.3g}"
    )
    if r["verdict"] == Verdict.UNREACHABLE:
        return (
            head + f"; with {r['n_a']} vs {r['n_b']} seeds the smallest possible {sided} p is "
            f"{r['min_p']:.3g}, and after the correction over the comparisons made at best "
            f"{r['min_p_holm']:.3g} > {alpha:g}: these seeds cannot reach significance."
        )
    words = {
        Verdict.AHEAD: f"significant at {alpha:g}: {r['a']} scores higher",
        Verdict.BEHIND: f"significant at {alpha:g}: {r['a']} scores lower",
        Verdict.NOT_SIGNIFICANT: f"not significant at {alpha:g}",
        Verdict.NO_DATA: "no runs to test",
    }
    return head + f"; {words[Verdict(r['verdict'])]}."
