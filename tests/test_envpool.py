"""backend envpool: clear errors, episodes that depend on their seed alone, same dynamics.

Every test but the first needs envpool (`pip install -e '.[fast]'`) and is skipped without it.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from tree_es.compiled import TreeLayout
from tree_es.config import ConfigError
from tree_es.fitness import Aborted, Evaluator, episode_seeds
from tree_es.modelfile import load_model
from tree_es.runners import make_runner
from tree_es.tree import Tree


def _has_envpool() -> bool:
    try:
        import envpool  # noqa: F401
    except ImportError:
        return False
    return True


needs_envpool = pytest.mark.skipif(not _has_envpool(), reason="envpool is not installed (pip install -e '.[fast]')")
LANDER_TREE = Path(__file__).parent / "data" / "lander_tree.json"


def test_missing_envpool_is_a_config_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "envpool", None)  # makes `import envpool` raise ImportError
    with pytest.raises(ConfigError, match=r"envpool is not installed: pip install -e '\.\[fast\]'"):
        make_runner("envpool", "CartPole-v1", {})


@needs_envpool
@pytest.mark.parametrize(("env_id", "kwargs"), [("FrozenLake-v1", {}), ("Pendulum-v1", {"g": 9.81})])
def test_env_without_twin_names_the_ids_envpool_has(env_id: str, kwargs: dict) -> None:
    with pytest.raises(ConfigError, match=env_id) as err:
        make_runner("envpool", env_id, kwargs)
    for twin in ("LunarLander-v3", "BipedalWalker-v3", "CartPole-v1", "Pendulum-v1"):
        assert twin in str(err.value)


@needs_envpool
def test_seeds_map_one_to_one_onto_int32() -> None:
    from tree_es.runners.envpool import envpool_seeds

    seeds = np.array([0, 1, 2**31 - 1, 2**31, 2**32 - 1])
    assert envpool_seeds(seeds) == [0, 1, 2**31 - 1, -(2**31), -1]
    train = np.concatenate([episode_seeds(0, "train", g, 5) for g in range(1, 100)])
    assert len(set(envpool_seeds(train))) == len(set(train.tolist()))


def _population(env_id: str, P: int, depth: int = 2) -> tuple[TreeLayout, np.ndarray]:
    runner = make_runner("gymnasium", env_id, {})
    adapter = runner.adapter("linear")
    rng = np.random.default_rng(0)
    tree = Tree.complete(depth, adapter.n_inputs, adapter.n_outputs, "linear", rng, 0.1)
    return TreeLayout.of(tree), tree.get_weights() + 0.5 * rng.standard_normal((P, tree.n_weights))


@needs_envpool
@pytest.mark.parametrize("env_id", ["LunarLander-v3", "BipedalWalker-v3"])
def test_episode_depends_on_its_seed_alone(env_id: str) -> None:
    layout, W = _population(env_id, 4)
    seeds = episode_seeds(1, "train", 1, 3)
    with Evaluator(env_id, {}, 300, backend="envpool") as ev:
        a = ev.episodes(layout, W, seeds)
        b = ev.episodes(layout, W[::-1], seeds[::-1])  # other rows around, other order
        c = ev.episodes(layout, W[1:2], seeds[2:])  # one row alone
        d = ev.episodes(layout, W, seeds)  # again: nothing carried over from earlier calls
    np.testing.assert_array_equal(a.returns, b.returns[::-1, ::-1])
    assert c.returns[0, 0] == a.returns[1, 2] and c.lengths[0, 0] == a.lengths[1, 2]
    np.testing.assert_array_equal(a.returns, d.returns)
    assert (a.lengths <= 300).all()


@needs_envpool
def test_two_workers_equal_one() -> None:
    layout, W = _population("LunarLander-v3", 5)
    seeds = episode_seeds(2, "train", 1, 3)
    with (
        Evaluator("LunarLander-v3", {}, backend="envpool") as one,
        Evaluator("LunarLander-v3", {}, backend="envpool", workers=2) as two,
    ):
        a, b = one.episodes(layout, W, seeds, count=True), two.episodes(layout, W, seeds, count=True)
    np.testing.assert_array_equal(a.returns, b.returns)
    np.testing.assert_array_equal(a.counts, b.counts)
    # every step visits one root-to-leaf path: depth + 1 nodes of a complete tree
    np.testing.assert_array_equal(a.counts.sum(1), a.lengths.sum(1) * (layout.depth + 1))


@needs_envpool
def test_trained_lander_scores_alike_on_both_backends() -> None:
    """Same tree, same test seeds, different simulators: the return distributions agree.

    The backends run different episodes for a seed (docs/speed.md), so only distributions
    can agree: for returns and for episode lengths, the means within three standard errors
    of their difference, and a two-sample Kolmogorov-Smirnov test that does not reject
    (p > 0.01). (Over 500 episodes: 193.6 and 191.4, KS p = 0.996; docs/speed.md.)
    """
    from scipy import stats

    model, meta = load_model(LANDER_TREE)
    seeds = episode_seeds(0, "test", 0, 150)
    results = {}
    for backend in ("gymnasium", "envpool"):
        with Evaluator(meta["env"], {}, backend=backend, obs_scaling=meta.get("obs_scaling", "none")) as ev:
            results[backend] = ev.episodes(model.layout(), model.get_weights()[None, :], seeds)
    for field in ("returns", "lengths"):
        g = getattr(results["gymnasium"], field)[0].astype(float)
        e = getattr(results["envpool"], field)[0].astype(float)
        se = np.sqrt(g.var(ddof=1) / g.size + e.var(ddof=1) / e.size)
        assert abs(g.mean() - e.mean()) < 3 * se, field
        assert stats.ks_2samp(g, e).pvalue > 0.01, field
    assert results["gymnasium"].returns.mean() > 100  # the stored tree lands: not a check between two crashes


@needs_envpool
def test_results_pinned_to_the_single_pool_runner() -> None:
    """Values from the runner before groups in flight and flat pool calls (one pool, public
    `step`): the changes made it faster, not different."""
    layout, W = _population("LunarLander-v3", 4)
    with Evaluator("LunarLander-v3", {}, backend="envpool") as ev:
        ep = ev.episodes(layout, W, episode_seeds(5, "train", 1, 3), count=True)
    assert ep.lengths.tolist() == [[81, 87, 55], [104, 159, 194], [51, 87, 50], [104, 159, 194]]
    assert float(ep.returns.sum()) == -8936.730076223612
    assert float(ep.returns[0, 0]).hex() == "-0x1.0f3b6ba688000p+9"
    assert int(ep.counts.sum()) == 3975


@needs_envpool
@pytest.mark.parametrize(("env_id", "nsteps"), [("LunarLander-v3", 0), ("BipedalWalker-v3", 150)])
def test_groups_in_flight_and_flat_calls_change_nothing(
    env_id: str, nsteps: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    from tree_es.runners import envpool as backend

    layout, W = _population(env_id, 6)
    seeds = episode_seeds(3, "train", 1, 3)  # 18 rows: 2 or 3 groups of at least LANE_MIN_ROWS

    def run(lanes: int, flat: bool) -> object:
        monkeypatch.setattr(backend, "LANES", lanes)
        if not flat:
            monkeypatch.setattr(backend, "_flat_calls", lambda pool: None)
        with Evaluator(env_id, {}, nsteps, backend="envpool") as ev:
            return ev.episodes(layout, W, seeds, count=True, collect=True)

    ref = run(1, flat=False)  # one pool through envpool's public send/recv
    for lanes in (2, 3):
        ep = run(lanes, flat=True)
        for field in ("returns", "lengths", "nonfinite", "counts", "obs_sum", "obs_sq"):
            np.testing.assert_array_equal(getattr(ep, field), getattr(ref, field), err_msg=f"{lanes} lanes: {field}")
    assert ref.lengths.max() <= (nsteps or 1000) and ref.lengths.min() < ref.lengths.max()


@needs_envpool
def test_abort_with_a_step_in_flight_leaves_the_evaluator_usable() -> None:
    """`Aborted` raised (budget, then signal) while the other group of rows is still stepping:
    the evaluator stays usable and gives the same results."""
    layout, W = _population("LunarLander-v3", 6)
    seeds = episode_seeds(4, "train", 1, 2)  # 12 rows: two groups
    with Evaluator("LunarLander-v3", {}, backend="envpool") as ev:
        full = ev.episodes(layout, W, seeds)
        with pytest.raises(Aborted) as err:
            ev.episodes(layout, W, seeds, step_limit=int(full.lengths.sum()) // 2)
        assert err.value.reason == "budget"
        ev.control.stop()
        with pytest.raises(Aborted) as err:
            ev.episodes(layout, W, seeds)
        assert err.value.reason == "signal"
        ev.control.clear()
        again = ev.episodes(layout, W, seeds)
    np.testing.assert_array_equal(again.returns, full.returns)
    np.testing.assert_array_equal(again.lengths, full.lengths)
