"""Tests written for mutants that survived a mutation run (docs/testing.md, `tools/mutate.py`).

Each test names the behaviour the surviving mutant changed without any other test noticing:
defaults that must stay what the docs say, row orders, the type checks of env_kwargs.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from tree_es.study import stats

X = [0.0, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0]
Y = [3.0, 1.0, 4.0, 1.0, 5.0, 9.0, 2.0, 6.0]
Z = [-0.802, -1.324, -0.248, 0.42, 1.136, 0.11, -0.553, -0.785, 0.749, 1.635, 0.273, -1.233, -0.958, 1.6, 0.203]


# ---- stats: the documented defaults (2000 resamples, seed 0, alpha 0.05) ----------------------
def test_bootstrap_defaults_are_2000_resamples_seed_0() -> None:
    assert stats.stratified_bootstrap_ci(Z) == stats.stratified_bootstrap_ci(Z, stats.iqm, 2000, 0.05, 0)
    assert stats.stratified_bootstrap_ci(Z) != stats.stratified_bootstrap_ci(Z, reps=2001)
    assert stats.probability_of_improvement_ci(X, Y) == stats.probability_of_improvement_ci(X, Y, 2000, 0.05, 0)
    assert stats.probability_of_improvement_ci(X, Y) != stats.probability_of_improvement_ci(X, Y, seed=1)
    taus = [0.5, 3.0, 10.0]
    default = stats.performance_profile_ci(X, taus)
    explicit = stats.performance_profile_ci(X, taus, 2000, 0.05, 0)
    for a, b in zip(default, explicit):
        np.testing.assert_array_equal(a, b)


def _summary() -> pd.DataFrame:
    # envs deliberately out of order; "linear" has only NaN scores on env B
    rows = []
    for env in ("B", "A"):
        for i, (x, y) in enumerate(zip(X, Y)):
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
    x = np.array(X) + 1.0
    y = np.array(Y) - np.arange(8)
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


# ---- env_kwargs: each value has the type of the constructor's default ---------------------------


# ---- stats: argument checks, ties, several tasks -------------------------------------------------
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


# ---- the evaluator: workers, counts, observation sums, aborts -------------------------------------


# ---- policy: names, thresholds, spec info -------------------------------------------------------


# ---- tree and compiled tree: pruning with visits, counting paths ----------------------------------


# ---- second run's survivors -----------------------------------------------------------------------
def test_poi_interval_over_two_tasks_is_pinned() -> None:
    got = stats.probability_of_improvement_ci({"a": X, "b": Z[:8]}, {"a": Y, "b": Z[8:]}, reps=500, seed=3)
    assert got == pytest.approx((0.47433035714285715, 0.2569614955357143, 0.7027064732142856), rel=1e-12)


def test_profile_ci_without_scores_is_nan_of_the_taus_shape() -> None:
    for part in stats.performance_profile_ci([], [0.0, 1.0]):
        assert part.shape == (2,) and np.isnan(part).all()


def test_summarize_passes_its_seed_and_sorts_labels() -> None:
    rows = [{"env": "A", "label": label, "test_mean": z} for label, z in zip(["tree/linear", "tree/constant"] * 8, Z)]
    summary = pd.DataFrame(rows)
    table = stats.summarize(summary, reps=300, seed=5)
    assert table["label"].tolist() == ["tree/constant", "tree/linear"]
    linear = np.array(Z[0::2])
    assert tuple(table.iloc[1][["iqm", "iqm_lo", "iqm_hi"]]) == stats.stratified_bootstrap_ci(
        linear, stats.iqm, 300, 0.05, 5
    )
    assert not stats.summarize(summary).equals(stats.summarize(summary, reps=2001))  # the default is 2000
    pd.testing.assert_frame_equal(stats.summarize(summary), stats.summarize(summary, reps=2000, seed=0))
    summary = pd.concat([summary, pd.DataFrame([{"env": "A", "label": "linear", "test_mean": 0.0}] * 2)])
    table = stats.improvement_table(summary, reps=50)
    assert table["label_x"].tolist() == ["tree/constant", "tree/linear"]  # the tree labels sorted


# ---- survivors of the run of 2026-12-17 ------------------------------------------------------------
def test_profile_ci_default_is_2000_resamples() -> None:
    taus = np.linspace(-1.5, 1.5, 13)
    default = stats.performance_profile_ci(Z, taus)
    for a, b in zip(default, stats.performance_profile_ci(Z, taus, 2000, 0.05, 0)):
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(default[1], stats.performance_profile_ci(Z, taus, reps=2001)[1])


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
        for i, (x, y) in enumerate(zip(X, Y)):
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
            for z in Z
        ]
    )
    anchors = {"A": float(np.min(Z)), "B": 2 * float(np.min(Z))}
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
