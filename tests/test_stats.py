"""Exact-value and property tests of tree_es.study.stats (rliable-style statistics across seeds)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import mannwhitneyu, trim_mean

from tree_es.study import stats

REPS = 200
NAN3 = (np.nan, np.nan, np.nan)


def assert_triple(got: tuple[float, float, float], want: tuple[float, float, float]) -> None:
    np.testing.assert_allclose(np.array(got, dtype=float), np.array(want, dtype=float))


# -- iqm -----------------------------------------------------------------------------------


def test_iqm_of_one_to_eight_is_mean_of_middle_four():
    assert stats.iqm(np.arange(1, 9)) == pytest.approx((3 + 4 + 5 + 6) / 4) == 4.5


@pytest.mark.parametrize(
    "x, by_hand",
    [
        # n = 6: trim_mean cuts int(1.5) = 1 score from each end, not 1.5.
        ([1, 2, 3, 4, 5, 100], (2 + 3 + 4 + 5) / 4),
        # n = 10, unsorted: cuts int(2.5) = 2 from each end of -50 2 3 4 5 6 7 8 10 1000.
        ([10, -50, 3, 4, 5, 6, 7, 8, 1000, 2], (3 + 4 + 5 + 6 + 7 + 8) / 6),
    ],
)
def test_iqm_with_fractional_trim_matches_scipy_and_hand(x, by_hand):
    assert stats.iqm(x) == pytest.approx(by_hand)
    assert stats.iqm(x) == pytest.approx(trim_mean(x, 0.25))


def test_iqm_flattens_drops_nan_and_is_nan_when_empty():
    assert stats.iqm(np.arange(1, 9).reshape(2, 4)) == 4.5
    assert stats.iqm([1, 2, np.nan, 3, 4, 5, 6, 7, 8]) == 4.5
    assert np.isnan(stats.iqm([]))
    assert np.isnan(stats.iqm([np.nan, np.nan]))


# -- stratified bootstrap ------------------------------------------------------------------


def test_ci_of_constant_sample_collapses_to_the_value():
    assert_triple(stats.stratified_bootstrap_ci(np.full(7, 3.25), reps=REPS), (3.25,) * 3)


def test_ci_of_one_run_collapses_and_of_no_run_is_nan():
    assert_triple(stats.stratified_bootstrap_ci([7.0, np.nan], reps=REPS), (7.0,) * 3)
    assert_triple(stats.stratified_bootstrap_ci([], reps=REPS), NAN3)
    assert_triple(stats.stratified_bootstrap_ci({"a": [np.nan]}, reps=REPS), NAN3)


def test_ci_contains_point_is_deterministic_and_narrows_with_more_data():
    rng = np.random.default_rng(1)
    small, large = rng.normal(size=10), rng.normal(size=400)
    point, lo, hi = stats.stratified_bootstrap_ci(small, reps=REPS, seed=3)
    assert point == stats.iqm(small)
    assert lo < point < hi
    assert stats.stratified_bootstrap_ci(small, reps=REPS, seed=3) == (point, lo, hi)
    assert stats.stratified_bootstrap_ci(small, reps=REPS, seed=4) != (point, lo, hi)
    _, lo_l, hi_l = stats.stratified_bootstrap_ci(large, reps=REPS, seed=3)
    assert hi_l - lo_l < (hi - lo) / 2


def test_iqm_fast_path_equals_the_generic_loop():
    scores = {"a": np.random.default_rng(2).normal(size=9), "b": [1.0, 5.0, np.nan, 2.0]}
    fast = stats.stratified_bootstrap_ci(scores, stats.iqm, reps=REPS, seed=8)
    slow = stats.stratified_bootstrap_ci(scores, lambda s: stats.iqm(s), reps=REPS, seed=8)
    assert_triple(fast, slow)


def test_bootstrap_is_stratified_by_task():
    # Every stratified resample keeps three runs of each task, so the pooled mean is 0.5;
    # resampling the pooled six runs instead would spread it over [0, 1].
    scores = {"a": [0.0, 0.0, 0.0], "b": [1.0, 1.0, 1.0]}
    assert_triple(stats.stratified_bootstrap_ci(scores, np.mean, reps=REPS), (0.5,) * 3)


def test_two_d_scores_are_runs_by_tasks_and_task_order_does_not_matter():
    a = np.array([[1.0, 10.0], [2.0, 20.0], [3.0, 30.0]])
    from_matrix = stats.stratified_bootstrap_ci(a, reps=REPS, seed=5)
    for tasks in ({"0": a[:, 0], "1": a[:, 1]}, {"1": a[:, 1], "0": a[:, 0]}):
        assert from_matrix == stats.stratified_bootstrap_ci(tasks, reps=REPS, seed=5)
    assert from_matrix[0] == stats.iqm(a)


def test_bad_reps_or_alpha_raise():
    with pytest.raises(ValueError, match="reps"):
        stats.stratified_bootstrap_ci([1.0, 2.0], reps=0)
    with pytest.raises(ValueError, match="alpha"):
        stats.probability_of_improvement_ci([1.0], [2.0], alpha=1.0)


# -- probability of improvement ------------------------------------------------------------


@pytest.mark.parametrize(
    "x, y, want",
    [
        ([1, 2], [0, 0], 1.0),
        ([0, 0], [1, 2], 0.0),
        ([1, 2, 3], [1, 2, 3], 0.5),
        ([4, 4], [4], 0.5),
        # pairs (1,1) tie 0.5, (1,3) 0, (2,1) 1, (2,3) 0 -> 1.5 / 4
        ([1, 2], [1, 3], 0.375),
        ([1, 2, np.nan], [1, 3, np.nan], 0.375),
    ],
)
def test_probability_of_improvement_by_hand(x, y, want):
    assert stats.probability_of_improvement(x, y) == pytest.approx(want)


def test_probability_of_improvement_is_mann_whitney_u_over_nm():
    x, y = [3.0, 1.0, 4.0, 1.0, 5.0], [2.0, 7.0, 1.0, 8.0]
    u = mannwhitneyu(x, y).statistic
    assert stats.probability_of_improvement(x, y) == pytest.approx(u / (len(x) * len(y)))


def test_probability_of_improvement_over_tasks_is_mean_of_tasks():
    x, y = {"a": [1, 2], "b": [1, 2]}, {"a": [0, 0], "b": [1, 3]}
    assert stats.probability_of_improvement(x, y) == pytest.approx((1.0 + 0.375) / 2)
    with pytest.raises(ValueError, match="same tasks"):
        stats.probability_of_improvement({"a": [1]}, {"b": [1]})


def test_probability_of_improvement_empty_side_is_nan():
    assert np.isnan(stats.probability_of_improvement([1.0], [np.nan]))
    assert_triple(stats.probability_of_improvement_ci([], [1.0], reps=REPS), NAN3)


def test_probability_of_improvement_ci_matches_a_naive_bootstrap():
    x, y = np.array([0.3, 1.2, 0.7, 2.0, 1.1]), np.array([0.5, 0.9, 1.5])
    got = stats.probability_of_improvement_ci(x, y, reps=REPS, seed=11)
    rng = np.random.default_rng(11)
    ix = rng.integers(0, x.size, size=(REPS, x.size))
    iy = rng.integers(0, y.size, size=(REPS, y.size))
    boot = [stats.probability_of_improvement(x[i], y[j]) for i, j in zip(ix, iy)]
    want = (stats.probability_of_improvement(x, y), *np.percentile(boot, [2.5, 97.5]))
    assert_triple(got, want)
    assert got[1] <= got[0] <= got[2]


def test_probability_of_improvement_ci_of_single_runs_collapses():
    assert_triple(stats.probability_of_improvement_ci([2.0], [1.0], reps=REPS), (1.0,) * 3)


@settings(max_examples=50, deadline=None)
@given(
    st.lists(st.floats(-1e6, 1e6), min_size=1, max_size=12),
    st.lists(st.floats(-1e6, 1e6), min_size=1, max_size=12),
)
def test_probability_of_improvement_is_complementary(x, y):
    forward = stats.probability_of_improvement(x, y)
    backward = stats.probability_of_improvement(y, x)
    assert 0.0 <= forward <= 1.0
    assert forward + backward == pytest.approx(1.0, abs=1e-12)


# -- performance profiles ------------------------------------------------------------------


def test_performance_profile_of_known_sample():
    profile = stats.performance_profile([1, 2, 3, 4, np.nan], [0, 1, 2.5, 4])
    np.testing.assert_allclose(profile, [1.0, 0.75, 0.5, 0.0])


def test_performance_profile_weighs_tasks_equally():
    # task a: 1 of 2 runs above 0.5, task b: 4 of 4 -> (0.5 + 1) / 2, not 5 / 6
    profile = stats.performance_profile({"a": [0, 1], "b": [1, 1, 1, 1]}, 0.5)
    np.testing.assert_allclose(profile, [0.75])
    assert np.isnan(stats.performance_profile([], [0, 1])).all()


def test_performance_profile_ci_matches_bootstrap_of_the_fraction():
    x = np.array([0.1, 0.4, 0.5, 0.9, 1.3, 2.0])
    taus = np.array([0.0, 0.45, 1.0])
    profile, lo, hi = stats.performance_profile_ci(x, taus, reps=REPS, seed=2)
    np.testing.assert_allclose(profile, [1.0, 4 / 6, 2 / 6])
    for k, tau in enumerate(taus):
        want = stats.stratified_bootstrap_ci(x, lambda s, t=tau: np.mean(s > t), reps=REPS, seed=2)
        assert_triple((profile[k], lo[k], hi[k]), want)


def test_performance_profile_ci_of_one_run_collapses():
    profile, lo, hi = stats.performance_profile_ci([1.0], [0.0, 2.0], reps=REPS)
    np.testing.assert_array_equal(profile, [1.0, 0.0])
    np.testing.assert_array_equal(lo, profile)
    np.testing.assert_array_equal(hi, profile)


# -- normalize -----------------------------------------------------------------------------


def test_normalize_maps_low_to_zero_and_high_to_one():
    scaled = stats.normalize([-100, 50, 200, np.nan], -100, 200)
    np.testing.assert_allclose(scaled, [0, 0.5, 1, np.nan])
    np.testing.assert_allclose(stats.normalize([10, 10], [0, 5], [20, 15]), [0.5, 0.5])
    with pytest.raises(ValueError):
        stats.normalize([1.0], 3.0, 3.0)


# -- tables --------------------------------------------------------------------------------


@pytest.fixture
def summary() -> pd.DataFrame:
    rows = [
        ("A", "tree/linear", [3.0, 4.0, 5.0]),
        ("A", "tree/constant", [1.0, 2.0, np.nan]),
        ("A", "linear", [2.0, 2.0]),
        ("A", "mlp", [np.nan]),
        ("B", "tree/perceptron", [1.0]),
        ("B", "mlp", [0.0, 1.0]),
    ]
    return pd.DataFrame(
        [
            {"env": env, "label": label, "seed": seed, "test_mean": score}
            for env, label, scores in rows
            for seed, score in enumerate(scores)
        ]
    )


def test_summarize_by_hand(summary):
    table = stats.summarize(summary, reps=REPS).set_index(["env", "label"])
    assert list(table.columns) == ["n", "mean", "median", "iqm", "iqm_lo", "iqm_hi"]
    exact = ["n", "mean", "median", "iqm"]
    assert table.loc[("A", "tree/linear"), exact].tolist() == [3, 4.0, 4.0, 4.0]
    assert table.loc[("A", "tree/constant"), exact].tolist() == [2, 1.5, 1.5, 1.5]
    assert_triple(table.loc[("A", "linear"), ["iqm", "iqm_lo", "iqm_hi"]], (2.0,) * 3)
    assert_triple(table.loc[("B", "tree/perceptron"), ["iqm", "iqm_lo", "iqm_hi"]], (1.0,) * 3)
    empty = table.loc[("A", "mlp")]
    assert empty["n"] == 0 and empty.drop("n").isna().all()
    lo, hi = table.loc[("A", "tree/linear"), ["iqm_lo", "iqm_hi"]]
    assert 3.0 <= lo <= 4.0 <= hi <= 5.0
    again = stats.summarize(summary, reps=REPS).set_index(["env", "label"])
    pd.testing.assert_frame_equal(table, again)


def test_summarize_names_a_missing_column(summary):
    with pytest.raises(KeyError, match="val_mean"):
        stats.summarize(summary, score="val_mean")


def test_improvement_table_pairs_within_env_only(summary):
    table = stats.improvement_table(summary, reps=REPS)
    assert list(table.columns) == ["env", "label_x", "label_y", "n_x", "n_y", "poi", "poi_lo", "poi_hi"]
    got = {(r.env, r.label_x, r.label_y): (r.n_x, r.n_y, r.poi) for r in table.itertuples()}
    # A/mlp has no finite score, B has no linear: those pairs are absent, not NaN.
    assert got.keys() == {
        ("A", "tree/constant", "linear"),
        ("A", "tree/linear", "linear"),
        ("B", "tree/perceptron", "mlp"),
    }
    assert got[("A", "tree/constant", "linear")] == (2, 2, pytest.approx(0.25))
    assert got[("A", "tree/linear", "linear")] == (3, 2, pytest.approx(1.0))
    assert got[("B", "tree/perceptron", "mlp")] == (1, 2, pytest.approx(0.75))
    assert (table.poi_lo <= table.poi).all() and (table.poi <= table.poi_hi).all()
    pd.testing.assert_frame_equal(table, stats.improvement_table(summary, reps=REPS))


def test_improvement_table_of_no_pairs_is_empty(summary):
    table = stats.improvement_table(summary[summary.label.str.startswith("tree/")], reps=REPS)
    assert table.empty and list(table.columns) == list(stats.IMPROVEMENT_COLUMNS)


def _anchored() -> pd.DataFrame:
    """Two envs with fixed anchors: A (random 0, threshold 10), B (random -100, threshold 100);
    x and y ran on both, z only on A, and the sanity check S has every run above its threshold."""
    rows = [
        ("A", "x", [2.0, 4.0, 6.0]),
        ("A", "y", [1.0, 1.0, 3.0]),
        ("A", "z", [9.0]),
        ("B", "x", [0.0, 50.0]),
        ("B", "y", [-100.0, 100.0]),
        ("S", "x", [482.1, 500.0]),
        ("S", "y", [490.0, 499.0]),
    ]
    thresholds = {"A": 10.0, "B": 100.0, "S": 475.0}
    return pd.DataFrame(
        [
            {"env": env, "label": label, "seed": i, "test_mean": x, "solve_threshold": thresholds[env]}
            for env, label, scores in rows
            for i, x in enumerate(scores)
        ]
    )


ANCHORS = {"A": 0.0, "B": -100.0, "S": 22.9}


def test_normalized_scores_put_the_random_policy_at_zero_and_the_threshold_at_one():
    frame = _anchored()
    norm = frame.assign(norm=stats.normalized_scores(frame, ANCHORS))
    np.testing.assert_allclose(norm.loc[(norm.env == "A") & (norm.label == "x"), "norm"], [0.2, 0.4, 0.6])
    np.testing.assert_allclose(norm.loc[(norm.env == "B") & (norm.label == "y"), "norm"], [0.0, 1.0])
    # a run between the random policy and the threshold scores in [0, 1]
    between = norm[(frame.test_mean >= frame.env.map(ANCHORS)) & (frame.test_mean <= frame.solve_threshold)]
    assert len(between) == 11 and between["norm"].between(0.0, 1.0).all()
    # every run above the threshold (CartPole's 482.1 > 475): a better run still scores higher, above 1
    s = norm[norm.env == "S"].sort_values("test_mean")["norm"].to_numpy()
    assert (np.diff(s) > 0).all() and (s > 1).all()
    # no anchor, or no threshold above it: no scale
    assert stats.normalized_scores(frame, {"A": 0.0})[frame.env != "A"].isna().all()
    assert stats.normalized_scores(frame.assign(solve_threshold=-200.0), ANCHORS).isna().all()


def test_the_aggregate_pools_one_environment_set_for_every_model_without_the_sanity_checks():
    frame = _anchored()
    pooled, envs, dropped = stats.aggregate_set(frame, ANCHORS, exclude=["S"])
    assert envs == ["A", "B"] and dropped == ["z"]  # z ran on A only
    assert set(pooled["label"]) == {"x", "y"} and "S" not in set(pooled["env"])
    table = stats.aggregate_table(frame, ANCHORS, reps=REPS, exclude=["S"]).set_index("label")
    assert list(table.index) == ["x", "y"]
    assert table["n_envs"].tolist() == [2, 2] and table["n"].tolist() == [5, 5]
    # x: 0.2, 0.4, 0.6 on A and 0.5, 0.75 on B; IQM of the five (trim one each end) = 0.5
    assert table.loc["x", "iqm"] == pytest.approx(stats.iqm([0.2, 0.4, 0.6, 0.5, 0.75]))
    profiles = stats.aggregate_profiles(frame, ANCHORS, [0.0], reps=REPS, exclude=["S"]).set_index("label")
    # at tau = 0 the profile counts the runs above the random policy, env by env: not a floor of 0.58
    assert profiles.loc["x", "fraction"] == pytest.approx(1.0)
    assert profiles.loc["y", "fraction"] == pytest.approx((1.0 + 0.5) / 2)
