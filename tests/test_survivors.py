"""Tests written for mutants that survived a mutation run (docs/testing.md, `tools/mutate.py`).

Each test names the behaviour the surviving mutant changed without any other test noticing:
defaults that must stay what the docs say, row orders, the type checks of env_kwargs.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from tree_es.config import ConfigError
from tree_es.policy import check_env_kwargs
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
@pytest.mark.parametrize(
    "env_id, kwargs, ok",
    [
        ("BipedalWalker-v3", {"hardcore": True}, True),
        ("BipedalWalker-v3", {"hardcore": 1}, False),  # a bool default takes only true/false
        ("BipedalWalker-v3", {"hardcore": "false"}, False),
        ("MountainCarContinuous-v0", {"goal_velocity": 1}, True),  # an int default
        ("MountainCarContinuous-v0", {"goal_velocity": True}, False),  # a bool is not an integer
        ("LunarLander-v3", {"gravity": -5}, True),  # a float default takes ints and floats
        ("LunarLander-v3", {"gravity": -5.5}, True),
        ("LunarLander-v3", {"gravity": True}, False),
        ("LunarLander-v3", {"gravity": math.nan}, False),
        ("LunarLander-v3", {"gravity": math.inf}, False),
        ("LunarLander-v3", {"gravity": "x"}, False),
    ],
)
def test_env_kwargs_types_follow_the_defaults(env_id: str, kwargs: dict, ok: bool) -> None:
    if ok:
        check_env_kwargs(env_id, kwargs)
    else:
        (key,) = kwargs
        with pytest.raises(ConfigError, match=f"env_kwargs: {key}=.* for {env_id} must be "):
            check_env_kwargs(env_id, kwargs)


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
def _lander_population(P: int = 5) -> tuple:
    from tree_es.compiled import TreeLayout
    from tree_es.tree import Tree

    rng = np.random.default_rng(11)
    tree = Tree.complete(2, 8, 4, "constant", rng, 1.0)
    return TreeLayout.of(tree), tree.get_weights() + rng.normal(size=(P, tree.n_weights))


def test_two_workers_equal_one_in_counts_and_observation_sums() -> None:
    from tree_es.fitness import Evaluator, episode_seeds

    layout, W = _lander_population()
    seeds = episode_seeds(3, "train", 1, 3)
    with Evaluator("LunarLander-v3", {}, nsteps=60, workers=1) as one:
        a = one.episodes(layout, W, seeds, count=True, collect=True)
    assert a.lengths.max() == 60 and a.lengths.min() < 60  # most episodes end at the step limit
    with Evaluator("LunarLander-v3", {}, nsteps=60, workers=2) as two:
        again = two.episodes(layout, W, seeds)  # while the worker starts, this process may run every row
        two.pool.submit(int).result()  # the worker is up (its initializer has run): rows are shared now
        b = two.episodes(layout, W, seeds, count=True, collect=True)
    for name in ("returns", "lengths", "nonfinite", "counts", "obs_sum", "obs_sq"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    np.testing.assert_array_equal(again.returns, a.returns)
    assert a.returns.shape == (5, 3) and a.counts.shape == (5, layout.n_nodes) and a.obs_sum.shape == (15, 8)
    # the root is visited once per step; every step reaches exactly one leaf
    np.testing.assert_array_equal(a.counts[:, 0], a.lengths.sum(1))
    leaves = [i for i, left in enumerate(layout.left) if left < 0]
    np.testing.assert_array_equal(a.counts[:, leaves].sum(1), a.lengths.sum(1))
    count, total, squares = a.obs_moments()
    assert count == a.lengths.sum() and total.shape == (8,) and (squares >= 0).all()
    assert a.obs_sum[:, 1].sum() == total[1]


@pytest.mark.parametrize("workers", [1, 2])
def test_step_limit_aborts_and_the_next_call_is_whole(workers: int) -> None:
    from tree_es.fitness import Aborted, Evaluator, episode_seeds

    layout, W = _lander_population(4)
    seeds = episode_seeds(3, "train", 2, 2)
    with Evaluator("LunarLander-v3", {}, workers=workers) as ev:
        full = ev.episodes(layout, W, seeds)
        total = int(full.lengths.sum())
        with pytest.raises(Aborted) as stop:
            ev.episodes(layout, W, seeds, step_limit=total - 1)
        assert stop.value.reason == "budget"
        exact = ev.episodes(layout, W, seeds, step_limit=total)  # exactly the budget is not past it
        np.testing.assert_array_equal(exact.returns, full.returns)
        ev.control.stop()
        with pytest.raises(Aborted, match=r"evaluation aborted \(signal\)"):
            ev.episodes(layout, W, seeds)
        ev.control.clear()
        np.testing.assert_array_equal(ev.episodes(layout, W, seeds).lengths, full.lengths)


def test_episodes_reshape_sums_counts_per_individual() -> None:
    from tree_es.fitness import Episodes

    ep = Episodes(
        np.arange(6.0),
        np.arange(6),
        np.array([0, 0, 1, 0, 0, 0], bool),
        np.arange(12).reshape(6, 2),
        np.ones((6, 3)),
        np.full((6, 3), 2.0),
    )
    r = ep.reshape(2, 3)
    np.testing.assert_array_equal(r.returns, [[0, 1, 2], [3, 4, 5]])
    np.testing.assert_array_equal(r.lengths, [[0, 1, 2], [3, 4, 5]])
    np.testing.assert_array_equal(r.nonfinite, [[False, False, True], [False, False, False]])
    np.testing.assert_array_equal(r.counts, [[0 + 2 + 4, 1 + 3 + 5], [6 + 8 + 10, 7 + 9 + 11]])
    assert r.obs_sum is ep.obs_sum and r.obs_sq is ep.obs_sq  # per row, as collected
    count, total, squares = r.obs_moments()  # the non-finite row 2 is left out
    assert count == 0 + 1 + 3 + 4 + 5
    np.testing.assert_array_equal(total, [5.0] * 3)
    np.testing.assert_array_equal(squares, [10.0] * 3)
    assert Episodes(np.zeros(1), np.zeros(1), np.zeros(1, bool)).obs_moments() is None


# ---- policy: names, thresholds, spec info -------------------------------------------------------
def test_env_family_names_and_thresholds() -> None:
    from tree_es.policy import action_names, env_spec_info, feature_names, solve_threshold

    assert feature_names("gymnasium.envs.box2d:LunarLander-v3", 8)[4] == "angle"  # module:Env-v0 ids too
    assert feature_names("ALE/Whatever-v5", 2) == ["x0", "x1"]
    assert action_names("LunarLanderContinuous-v3", 2) == ["main_throttle", "lateral_throttle"]
    assert action_names("CartPole-v1", 3) == ["a0", "a1", "a2"]  # a known family of another size
    assert solve_threshold("CartPole-v1", math.nan) == 475.0
    assert solve_threshold("CartPole-v1", 100) == 100.0 and isinstance(solve_threshold("CartPole-v1", 100), float)
    assert math.isnan(solve_threshold("Pendulum-v1", math.nan))
    assert env_spec_info("LunarLander-v3") == {
        "env": "LunarLander-v3",
        "reward_threshold": 200.0,
        "max_episode_steps": 1000,
        "n_inputs": 8,
        "n_outputs": 4,
        "discrete": True,
    }
    info = env_spec_info("Pendulum-v1")
    assert (info["reward_threshold"], info["max_episode_steps"], info["n_outputs"], info["discrete"]) == (
        None,
        200,
        1,
        False,
    )


# ---- tree and compiled tree: pruning with visits, counting paths ----------------------------------
def test_prune_with_visits_keeps_the_kept_nodes_counts() -> None:
    from tree_es.tree import Tree, prune_with_visits

    tree = Tree.complete(2, 2, 1, "constant", np.random.default_rng(0), 1.0)
    visits = [10, 0, 0, 0, 10, 6, 4]  # the left subtree was never reached
    pruned, kept = prune_with_visits(tree, visits)
    assert pruned.n_nodes == 3 and kept == [10, 6, 4]
    with pytest.raises(ValueError, match="got 3 counts for a tree of 7 nodes"):
        prune_with_visits(tree, [1, 2, 3])


def test_count_path_adds_one_visit_per_node_on_each_path() -> None:
    from tree_es.compiled import compile_tree
    from tree_es.tree import Tree

    tree = Tree.complete(2, 2, 1, "constant", np.random.default_rng(0), 1.0)
    c = compile_tree(tree)
    counts = np.zeros((1, 7), dtype=np.int64)
    c.count_path(np.array([3]), counts)  # leaf 3 = left, right: path 0 -> 1 -> 3
    c.count_path(np.array([6]), counts)  # leaf 6 = right, right: path 0 -> 4 -> 6
    np.testing.assert_array_equal(counts, [[2, 1, 0, 1, 1, 0, 1]])


def test_reprs_name_the_kind() -> None:
    from tree_es.functions import Linear
    from tree_es.tree import Node

    assert repr(Linear(3, 2)) == "Linear(n_inputs=3, n_outputs=2)"
    leaf = Node(Linear(3, 2))
    assert repr(leaf) == "Node(leaf, linear, subtree nodes=1)"


@pytest.mark.parametrize(
    "counts, kept",
    [
        ([0, 0, 0], [0, 1, 2]),  # never reached at all: nothing is known, nothing is pruned
        ([1, 0, 1], [2]),  # one visit is a visit
        ([1, 1, 0], [1]),
        ([3, 2, 1], [0, 1, 2]),
    ],
)
def test_prune_unvisited_boundaries(counts: list[int], kept: list[int]) -> None:
    from tree_es.tree import Tree, prune_unvisited

    tree = Tree.complete(1, 2, 1, "constant", np.random.default_rng(0), 1.0)
    pruned, index = prune_unvisited(tree, counts, return_index=True)
    assert index == kept and pruned.n_nodes == len(kept) and pruned.root.parent is None
    pruned.check()


def test_an_env_refusing_its_kwargs_is_named_with_the_first_line_of_its_error() -> None:
    from tree_es.policy import make_env

    with pytest.raises(ConfigError) as err:
        make_env("LunarLander-v3", {"gravity": 5.0})
    assert str(err.value) == (
        'env_kwargs: making LunarLander-v3 with env_kwargs {"gravity": 5.0} failed '
        "(AssertionError: gravity (current value: 5.0) must be between -12 and 0)"
    )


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


def test_evaluator_adapter_is_the_leafs() -> None:
    from tree_es.fitness import Evaluator

    with Evaluator("Pendulum-v1", {}) as ev:
        assert ev.adapter("perceptron").rescale and not ev.adapter("linear").rescale


def test_split_repr() -> None:
    from tree_es.tree import Tree

    tree = Tree.complete(1, 2, 1, "constant", np.random.default_rng(0))
    assert repr(tree.root) == "Node(split, linear, subtree nodes=3)"


def test_warm_growth_of_a_single_leaf_gives_the_fresh_root_the_mean_variance() -> None:
    import cma

    from tree_es import search
    from tree_es.models import build_model

    model = build_model("tree", 2, 1, np.random.default_rng(0), leaf="constant", init_depth=0)
    es = cma.CMAEvolutionStrategy(model.get_weights(), 0.5, {"verbose": -9, "seed": 1})
    for _ in range(3):
        X = es.ask()
        es.tell(X, [float(np.sum(np.asarray(x) ** 2)) for x in X])
    source, group = model.grow(np.random.default_rng(1))
    cov = search._warm_covariance(es.sigma**2 * es.sm.C, source, group)
    fresh = np.flatnonzero(source < 0)
    assert fresh.size == 3  # the new root split: 2 coefficients and a bias
    old = es.sigma**2 * es.sm.C
    np.testing.assert_allclose(np.diag(cov)[fresh], np.mean(np.diag(old)), rtol=1e-12)
    assert not cov[np.ix_(fresh, np.flatnonzero(source >= 0))].any()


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
