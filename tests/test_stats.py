"""Exact-value and property tests of tree_es.study.stats (rliable-style statistics across seeds)."""

from __future__ import annotations

import math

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


# ---- documented defaults, argument checks and orders --------------------------------------------
SAMPLE_X = [0.0, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0]
SAMPLE_Y = [3.0, 1.0, 4.0, 1.0, 5.0, 9.0, 2.0, 6.0]
SAMPLE_Z = [-0.802, -1.324, -0.248, 0.42, 1.136, 0.11, -0.553, -0.785, 0.749, 1.635, 0.273, -1.233, -0.958, 1.6, 0.203]


def test_bootstrap_defaults_are_2000_resamples_seed_0() -> None:
    assert stats.stratified_bootstrap_ci(SAMPLE_Z) == stats.stratified_bootstrap_ci(SAMPLE_Z, stats.iqm, 2000, 0.05, 0)
    assert stats.stratified_bootstrap_ci(SAMPLE_Z) != stats.stratified_bootstrap_ci(SAMPLE_Z, reps=2001)
    assert stats.probability_of_improvement_ci(SAMPLE_X, SAMPLE_Y) == stats.probability_of_improvement_ci(
        SAMPLE_X, SAMPLE_Y, 2000, 0.05, 0
    )
    assert stats.probability_of_improvement_ci(SAMPLE_X, SAMPLE_Y) != stats.probability_of_improvement_ci(
        SAMPLE_X, SAMPLE_Y, seed=1
    )
    taus = [0.5, 3.0, 10.0]
    default = stats.performance_profile_ci(SAMPLE_X, taus)
    explicit = stats.performance_profile_ci(SAMPLE_X, taus, 2000, 0.05, 0)
    for a, b in zip(default, explicit):
        np.testing.assert_array_equal(a, b)


def _summary() -> pd.DataFrame:
    # envs deliberately out of order; "linear" has only NaN scores on env B
    rows = []
    for env in ("B", "A"):
        for i, (x, y) in enumerate(zip(SAMPLE_X, SAMPLE_Y)):
            rows.append({"env": env, "label": "tree/constant", "test_mean": x + (env == "B")})
            rows.append({"env": env, "label": "linear", "test_mean": math.nan if env == "B" else y})
            rows.append({"env": env, "label": "mlp", "test_mean": y - i})
    return pd.DataFrame(rows)


def test_improvement_table_sorted_complete_and_seeded() -> None:
    summary = _summary()
    table = stats.improvement_table(summary, reps=300, seed=4)
    # sorted by env, then label; the NaN-only baseline on B is skipped, the next one is not
    assert table[["env", "label_x", "label_y"]].values.tolist() == [
        ["A", "tree/constant", "linear"],
        ["A", "tree/constant", "mlp"],
        ["B", "tree/constant", "mlp"],
    ]
    x = np.array(SAMPLE_X) + 1.0
    y = np.array(SAMPLE_Y) - np.arange(8)
    assert tuple(table.iloc[2][["poi", "poi_lo", "poi_hi"]]) == stats.probability_of_improvement_ci(x, y, 300, 0.05, 4)
    pd.testing.assert_frame_equal(stats.improvement_table(summary), stats.improvement_table(summary, reps=2000, seed=0))


def test_summarize_defaults_and_order() -> None:
    summary = _summary()
    pd.testing.assert_frame_equal(stats.summarize(summary), stats.summarize(summary, reps=2000, alpha=0.05, seed=0))
    table = stats.summarize(summary, reps=300, seed=2)
    assert table[["env", "label"]].values.tolist() == [
        ["A", "linear"],
        ["A", "mlp"],
        ["A", "tree/constant"],
        ["B", "linear"],
        ["B", "mlp"],
        ["B", "tree/constant"],
    ]


def test_normalize_refuses_equal_bounds_with_its_message() -> None:
    with pytest.raises(ValueError, match="normalize: high must differ from low"):
        stats.normalize([1.0], [2.0], [2.0])
    np.testing.assert_array_equal(stats.normalize(np.array([1, 2, 3]), 1, 3), [0.0, 0.5, 1.0])  # ints become floats


def test_bootstrap_argument_bounds() -> None:
    assert stats.stratified_bootstrap_ci([1.0, 2.0, 3.0], reps=1)[0] == 2.0  # one resample is allowed
    for bad in ({"reps": 0}, {"reps": 2.0}, {"alpha": 0.0}, {"alpha": 1.0}):
        with pytest.raises(ValueError, match="reps must be a positive integer|alpha must be in"):
            stats.stratified_bootstrap_ci([1.0, 2.0], **bad)


def test_paired_tasks_errors_name_the_problem() -> None:
    with pytest.raises(ValueError, match="x and y must both be mappings task -> scores, or both arrays"):
        stats.probability_of_improvement({"a": [1.0]}, [1.0])
    with pytest.raises(ValueError, match=r"must have the same tasks; differ in \['b', 'c'\]"):
        stats.probability_of_improvement({"a": [1.0], "b": [2.0]}, {"a": [1.0], "c": [2.0]})


def test_profile_ci_counts_scores_above_tau_strictly_over_several_tasks() -> None:
    # a score equal to tau is not above it; two tasks weigh the same whatever their sizes
    scores = {"a": [1.0, 2.0, 3.0, 4.0], "b": [2.0, 2.0]}
    profile, lo, hi = stats.performance_profile_ci(scores, [2.0], reps=50, seed=0)
    np.testing.assert_array_equal(profile, [(2 / 4 + 0 / 2) / 2])
    assert 0.0 <= lo[0] <= profile[0] <= hi[0] <= 0.5


def test_summarize_accepts_one_column_name_and_names_missing_columns() -> None:
    summary = _summary()
    table = stats.summarize(summary, by="env", reps=50)
    assert table["env"].tolist() == ["A", "B"] and table["n"].tolist() == [24, 16]
    with pytest.raises(KeyError, match=r"summary has no column\(s\) \['score'\]"):
        stats.summarize(summary, score="score")


def test_poi_interval_over_two_tasks_is_pinned() -> None:
    got = stats.probability_of_improvement_ci(
        {"a": SAMPLE_X, "b": SAMPLE_Z[:8]}, {"a": SAMPLE_Y, "b": SAMPLE_Z[8:]}, reps=500, seed=3
    )
    assert got == pytest.approx((0.47433035714285715, 0.2569614955357143, 0.7027064732142856), rel=1e-12)


def test_profile_ci_without_scores_is_nan_of_the_taus_shape() -> None:
    for part in stats.performance_profile_ci([], [0.0, 1.0]):
        assert part.shape == (2,) and np.isnan(part).all()


def test_summarize_passes_its_seed_and_sorts_labels() -> None:
    rows = [
        {"env": "A", "label": label, "test_mean": z} for label, z in zip(["tree/linear", "tree/constant"] * 8, SAMPLE_Z)
    ]
    summary = pd.DataFrame(rows)
    table = stats.summarize(summary, reps=300, seed=5)
    assert table["label"].tolist() == ["tree/constant", "tree/linear"]
    linear = np.array(SAMPLE_Z[0::2])
    assert tuple(table.iloc[1][["iqm", "iqm_lo", "iqm_hi"]]) == stats.stratified_bootstrap_ci(
        linear, stats.iqm, 300, 0.05, 5
    )
    assert not stats.summarize(summary).equals(stats.summarize(summary, reps=2001))  # the default is 2000
    pd.testing.assert_frame_equal(stats.summarize(summary), stats.summarize(summary, reps=2000, seed=0))
    summary = pd.concat([summary, pd.DataFrame([{"env": "A", "label": "linear", "test_mean": 0.0}] * 2)])
    table = stats.improvement_table(summary, reps=50)
    assert table["label_x"].tolist() == ["tree/constant", "tree/linear"]  # the tree labels sorted


def test_profile_ci_default_is_2000_resamples() -> None:
    taus = np.linspace(-1.5, 1.5, 13)
    default = stats.performance_profile_ci(SAMPLE_Z, taus)
    for a, b in zip(default, stats.performance_profile_ci(SAMPLE_Z, taus, 2000, 0.05, 0)):
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(default[1], stats.performance_profile_ci(SAMPLE_Z, taus, reps=2001)[1])


def test_scores_of_more_than_two_dimensions_are_refused() -> None:
    with pytest.raises(
        ValueError, match=r"^scores must be 1-D \(runs\) or 2-D \(runs, tasks\), got shape \(2, 2, 2\)$"
    ):
        stats.stratified_bootstrap_ci(np.zeros((2, 2, 2)))


def test_normalized_scores_coerce_unreadable_cells_and_scale_a_single_run() -> None:
    summary = pd.DataFrame(
        {
            "env": ["A", "A", "A", "B"],
            "label": ["x"] * 4,
            "test_mean": pd.Series([0.0, "n/a", 4.0, 2.0], dtype=object),
            "solve_threshold": pd.Series([8.0, "n/a", 8.0, 10.0], dtype=object),
        }
    )
    got = stats.normalized_scores(summary, {"A": 0.0, "B": 0.0})
    # A: random 0 .. threshold 8, the unreadable score is NaN; B's one run: 2 of 0 .. 10
    np.testing.assert_array_equal(got.to_numpy(), [0.0, np.nan, 0.5, 0.2])


POOLED = {"A": -5.0, "B": 5.0}
"""Random-policy anchors of `_pooled`'s envs (thresholds 20 and 30)."""


def _pooled(env: str = "env") -> pd.DataFrame:
    """Two envs listed out of order, labels listed unsorted, "mlp" with no finite score."""
    rows = []
    for e, shift in (("B", 10.0), ("A", 0.0)):
        for i, (x, y) in enumerate(zip(SAMPLE_X, SAMPLE_Y)):
            for label, score in (("tree/constant", x + shift), ("linear", y * (i % 3) + shift), ("mlp", math.nan)):
                rows.append({env: e, "label": label, "test_mean": score, "solve_threshold": 20.0 + shift})
    return pd.DataFrame(rows)


def test_aggregate_table_labels_in_order_envs_counted_defaults_and_seed() -> None:
    summary = _pooled()
    table = stats.aggregate_table(summary, POOLED, reps=300)
    assert table["label"].tolist() == ["tree/constant", "linear", "mlp"]  # as the summary lists them
    assert table["n_envs"].tolist() == [2, 2, 0] and table["n"].tolist() == [16, 16, 0]
    assert table.iloc[2, 3:].isna().all()  # no finite score: NaN, not an error
    # each env's runs resampled within the env
    norm = summary.assign(norm=stats.normalized_scores(summary, POOLED))
    tasks = {e: norm.loc[(norm.env == e) & (norm.label == "linear"), "norm"].to_numpy() for e in ("A", "B")}
    assert tuple(table.iloc[1, 3:]) == stats.stratified_bootstrap_ci(tasks, stats.iqm, 300, 0.05, 0)
    default = stats.aggregate_table(summary, POOLED)
    pd.testing.assert_frame_equal(default, stats.aggregate_table(summary, POOLED, reps=2000, alpha=0.05, seed=0))
    assert not default.equals(stats.aggregate_table(summary, POOLED, reps=2001))
    assert not default.equals(stats.aggregate_table(summary, POOLED, seed=7))
    # another name for the env column
    renamed = stats.aggregate_table(_pooled("task"), POOLED, env="task", reps=300)
    pd.testing.assert_frame_equal(renamed, table)


def test_aggregate_profiles_defaults_seed_index_and_empty() -> None:
    summary = _pooled()
    taus = [0.25, 0.5, 0.75]
    profiles = stats.aggregate_profiles(summary, POOLED, taus, reps=300)
    assert profiles["label"].tolist() == ["tree/constant"] * 3 + ["linear"] * 3 + ["mlp"] * 3
    pd.testing.assert_index_equal(profiles.index, pd.RangeIndex(9))
    # 15 runs an env: bands fine enough to tell the resampling apart
    fine = pd.DataFrame(
        [
            {"env": e, "label": "x", "test_mean": z * (1 + k), "solve_threshold": 3.0 * (1 + k)}
            for k, e in enumerate("AB")
            for z in SAMPLE_Z
        ]
    )
    anchors = {"A": float(np.min(SAMPLE_Z)), "B": 2 * float(np.min(SAMPLE_Z))}
    grid = np.linspace(0.02, 0.98, 49)  # seeds other than 5 differ from it at 20 or more of these taus
    tasks = {e: stats.normalized_scores(fine, anchors)[fine.env == e].to_numpy() for e in ("A", "B")}
    _, lo, hi = stats.performance_profile_ci(tasks, grid, 300, 0.05, 5)
    got = stats.aggregate_profiles(fine, anchors, grid, reps=300, seed=5)
    np.testing.assert_array_equal(got["lo"], lo)
    np.testing.assert_array_equal(got["hi"], hi)
    default = stats.aggregate_profiles(fine, anchors, grid)
    pd.testing.assert_frame_equal(default, stats.aggregate_profiles(fine, anchors, grid, reps=2000, alpha=0.05, seed=0))
    for other in ({"reps": 2001}, {"seed": 1}, {"seed": 7}):
        assert not default.equals(stats.aggregate_profiles(fine, anchors, grid, **other)), other
    empty = stats.aggregate_profiles(summary.iloc[:0], POOLED, taus)
    assert empty.empty and list(empty.columns) == list(stats.PROFILE_COLUMNS)


def test_no_score_gives_nan_without_numpy_warnings() -> None:
    import warnings

    summary = pd.DataFrame({"env": ["A", "A"], "label": ["x", "x"], "test_mean": [math.nan, math.nan]})
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # "Mean of empty slice" and scipy's small-sample warning
        assert math.isnan(stats.iqm([math.nan]))
        row = stats.summarize(summary).iloc[0]
    assert row["n"] == 0 and row[["mean", "median", "iqm", "iqm_lo", "iqm_hi"]].isna().all()
