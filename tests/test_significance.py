"""Exact permutation tests, Holm's correction, effect sizes and verdicts (tree_es.study.significance)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from tree_es.study import significance as sig


# ---- permutation tests: hand-computed small cases -------------------------------------------
def test_three_vs_three_all_lower_has_the_smallest_one_sided_p():
    # only the observed split of the 20 puts all of 1, 2, 3 in a: p = 1/20
    r = sig.permutation_test([1, 2, 3], [4, 5, 6], alternative="less")
    assert r.p == pytest.approx(1 / 20) and r.exact and r.n_splits == 20
    assert r.statistic == pytest.approx(-3.0)
    assert sig.permutation_test([4, 5, 6], [1, 2, 3], alternative="greater").p == pytest.approx(0.05)
    assert sig.permutation_test([1, 2, 3], [4, 5, 6], alternative="greater").p == pytest.approx(1.0)
    assert sig.permutation_test([1, 2, 3], [4, 5, 6], alternative="two-sided").p == pytest.approx(0.1)


def test_two_vs_one_enumerates_three_splits():
    # splits of {1, 2, 3} into a pair and a single: a = {1,3}: 0, {1,2}: -1.5, {2,3}: +1.5
    r = sig.permutation_test([1, 3], [2], alternative="greater")
    assert r.statistic == 0.0 and r.p == pytest.approx(2 / 3) and r.n_splits == 3
    assert sig.permutation_test([1, 3], [2], alternative="two-sided").p == pytest.approx(1.0)
    assert sig.permutation_test([2, 3], [1], alternative="greater").p == pytest.approx(1 / 3)


def test_ties_count_as_extreme():
    assert sig.permutation_test([1, 1], [1, 1], alternative="greater").p == 1.0
    assert sig.permutation_test([1, 1], [1, 1], alternative="two-sided").p == 1.0


def test_mean_test_matches_scipy_exact_permutation_test():
    rng = np.random.default_rng(3)
    a, b = rng.normal(1.0, 1.0, 5), rng.normal(0.0, 1.0, 4)
    ours = sig.permutation_test(a, b, alternative="greater")
    ref = stats.permutation_test(
        (a, b),
        lambda x, y: np.mean(x) - np.mean(y),
        permutation_type="independent",
        n_resamples=np.inf,
        alternative="greater",
    )
    assert ours.exact and ours.n_splits == math.comb(9, 5)
    assert ours.p == pytest.approx(ref.pvalue)


def test_u_test_matches_scipy_exact_mann_whitney():
    a, b = [3.1, 7.2, 5.5, 9.0], [1.0, 4.2, 2.2, 6.1, 0.5]
    ours = sig.permutation_test(a, b, alternative="greater", statistic="u")
    ref = stats.mannwhitneyu(a, b, alternative="greater", method="exact")
    assert ours.statistic == ref.statistic == 17.0
    assert ours.p == pytest.approx(ref.pvalue)
    two = sig.permutation_test(a, b, alternative="two-sided", statistic="u")
    assert two.p == pytest.approx(stats.mannwhitneyu(a, b, alternative="two-sided", method="exact").pvalue)


def test_monte_carlo_is_seeded_valid_and_close_to_exact():
    a, b = [5.0, 6.0, 7.0, 8.0], [1.0, 2.0, 6.5, 3.0]
    exact = sig.permutation_test(a, b, alternative="greater")
    mc = sig.permutation_test(a, b, alternative="greater", max_exact=1, draws=20_000, seed=1)
    assert not mc.exact and mc.n_splits == 20_000
    assert mc.p == sig.permutation_test(a, b, alternative="greater", max_exact=1, draws=20_000, seed=1).p
    assert mc.p >= 1 / 20_001 and mc.p == pytest.approx(exact.p, abs=0.01)


def test_monte_carlo_p_counts_the_observed_split_when_no_draw_is_as_extreme():
    # 10 vs 10 fully separated runs: one split in C(20, 10) = 184,756 is as extreme, so none of
    # the 999 seeded draws is, and p = (1 + 0) / (1 + 999) exactly, never 0
    a, b = np.arange(10.0, 20.0), np.arange(10.0)
    mc = sig.permutation_test(a, b, alternative="greater", max_exact=1, draws=999, seed=0)
    assert not mc.exact and mc.n_splits == 999
    assert mc.p == 1 / 1000
    two = sig.permutation_test(a, b, alternative="two-sided", max_exact=1, draws=999, seed=0)
    assert two.p == 1 / 1000


def test_nans_are_dropped_and_an_empty_side_gives_nan():
    assert sig.permutation_test([4, 5, 6, np.nan], [1, 2, 3]).p == pytest.approx(0.05)
    assert math.isnan(sig.permutation_test([], [1, 2]).p)
    with pytest.raises(ValueError, match="alternative"):
        sig.permutation_test([1], [2], alternative="bigger")


# ---- smallest p, Holm, effect sizes ---------------------------------------------------------
def test_min_p_value():
    assert sig.min_p_value(3, 3) == pytest.approx(0.05)
    assert sig.min_p_value(3, 3, "two-sided") == pytest.approx(0.1)
    assert sig.min_p_value(5, 5) == pytest.approx(1 / 252)
    assert sig.min_p_value(2, 3, "two-sided", "mean") == pytest.approx(1 / 10)
    assert sig.min_p_value(2, 3, "two-sided", "u") == pytest.approx(2 / 10)
    # the bound is reached
    assert sig.permutation_test([6, 7, 8, 9, 10], [1, 2, 3, 4, 5]).p == pytest.approx(sig.min_p_value(5, 5))


def test_min_seeds():
    assert sig.min_seeds(8) == 5  # 8/252 = 0.032; 4 seeds: 8/70 = 0.11
    assert sig.min_seeds(8, alternative="two-sided") == 6  # 16/924; 5 seeds: 16/252 = 0.063
    assert sig.min_seeds(1) == 3


def test_holm_by_hand():
    # sorted 0.005, 0.01, 0.03, 0.04 -> 4*0.005, 3*0.01, 2*0.03, max(0.06, 1*0.04)
    out = sig.holm([0.01, 0.04, 0.03, 0.005])
    np.testing.assert_allclose(out, [0.03, 0.06, 0.06, 0.02])
    np.testing.assert_allclose(sig.holm([0.5, np.nan, 0.6]), [1.0, np.nan, 1.0])
    assert sig.holm([]).size == 0


def test_effect_sizes_exact():
    assert sig.cliffs_delta([1, 2, 3], [2]) == 0.0
    assert sig.cliffs_delta([3, 4], [1, 2, 3]) == pytest.approx(5 / 6)
    assert sig.probability_of_improvement([3, 4], [1, 2, 3]) == pytest.approx(11 / 12)
    assert sig.cliffs_delta([1, 2, 3], [4, 5, 6]) == -1.0
    assert math.isnan(sig.cliffs_delta([], [1.0]))


# ---- the comparison table -------------------------------------------------------------------
def _runs(env: str, label: str, scores: list[float]) -> list[dict]:
    return [{"env": env, "label": label, "seed": s, "test_mean": x} for s, x in enumerate(scores)]


def test_three_seeds_cannot_decide_after_holm():
    summary = pd.DataFrame(
        _runs("Pendulum-v1", "tree/linear", [-150, -140, -160])
        + _runs("Pendulum-v1", "linear", [-900, -800, -1000])
        + _runs("Pendulum-v1", "mlp", [-300, -200, -250])
    )
    table = sig.compare(summary, alternative="greater")
    assert list(table.columns) == sig.COMPARE_COLUMNS
    assert list(zip(table["a"], table["b"])) == [("tree/linear", "linear"), ("tree/linear", "mlp")]
    np.testing.assert_allclose(table["p"], [0.05, 0.05])
    np.testing.assert_allclose(table["p_holm"], [0.1, 0.1])
    np.testing.assert_allclose(table["min_p_holm"], [0.1, 0.1])
    assert list(table["verdict"]) == [sig.Verdict.UNREACHABLE] * 2
    assert table["diff"].iloc[0] == pytest.approx(750.0)
    assert table["poi"].tolist() == [1.0, 1.0]
    text = sig.verdict_sentence(table.iloc[0])
    assert "smallest possible one-sided p is 0.05" in text and "cannot reach significance" in text


def test_five_seeds_support_contradict_and_undecided():
    summary = pd.DataFrame(
        _runs("A", "tree/constant", [10, 11, 12, 13, 14])
        + _runs("A", "linear", [1, 2, 3, 4, 5])
        + _runs("B", "tree/constant", [1, 2, 3, 4, 5])
        + _runs("B", "mlp", [10, 11, 12, 13, 14])
        + _runs("C", "tree/constant", [1, 3, 5, 7, 9])
        + _runs("C", "linear", [2, 4, 6, 8, 10])
    )
    table = sig.compare(summary).set_index("env")  # two-sided, Holm over 3
    assert table.loc["A", "p"] == pytest.approx(2 / 252)
    assert table.loc["A", "p_holm"] == pytest.approx(3 * 2 / 252)
    assert table.loc["A", "verdict"] is sig.Verdict.AHEAD
    assert table.loc["B", "verdict"] is sig.Verdict.BEHIND
    assert table.loc["C", "verdict"] is sig.Verdict.NOT_SIGNIFICANT
    assert table.loc["C", "cliffs_delta"] == pytest.approx((10 - 15) / 25)
    assert bool(table["exact"].all()) and table["n_splits"].tolist() == [252] * 3


def test_compare_explicit_comparisons_and_bad_columns():
    summary = pd.DataFrame(_runs("A", "linear", [1, 2, 3]) + _runs("A", "mlp", [4, 5, 6]))
    table = sig.compare(summary, [("A", "mlp", "linear")], alternative="greater", statistic="u")
    assert table["statistic"].iloc[0] == "u" and table["p"].iloc[0] == pytest.approx(0.05)
    assert table["verdict"].iloc[0] is sig.Verdict.AHEAD  # one comparison: 0.05 <= 0.05
    with pytest.raises(KeyError, match="test_mean"):
        sig.compare(summary.drop(columns="test_mean"))


def test_sweeps_compare_experiments_not_pooled_labels():
    runs = (
        _runs("A", "tree/constant", [10, 11, 12])
        + _runs("A", "tree/constant", [0, 1, 2])
        + _runs("A", "linear", [5, 6, 7])
    )
    summary = pd.DataFrame(runs).assign(experiment=["big"] * 3 + ["small"] * 3 + ["lin"] * 3)
    pooled = sig.compare(summary)
    assert pooled["n_a"].tolist() == [6] and pooled["diff"].iloc[0] == pytest.approx(0.0)
    by_exp = sig.compare(
        summary, [("A", "big", "lin"), ("A", "small", "lin")], group_column="experiment", alternative="greater"
    )
    assert by_exp["n_a"].tolist() == [3, 3] and by_exp["p"].tolist() == pytest.approx([0.05, 1.0])
