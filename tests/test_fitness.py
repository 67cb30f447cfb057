"""Algorithm 1 over a population: seeds, lockstep episodes, workers, non-finite values."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from tree_es.compiled import TreeLayout
from tree_es.fitness import Evaluator, episode_seeds, fitness
from tree_es.runners.gym import GymRunner
from tree_es.tree import Tree


def test_seeds_disjoint_and_deterministic() -> None:
    train = np.concatenate([episode_seeds(0, "train", g, 5) for g in range(1, 200)])
    val = episode_seeds(0, "validation", 0, 50)
    test = episode_seeds(0, "test", 0, 100)
    assert set(train).isdisjoint(val) and set(train).isdisjoint(test) and set(val).isdisjoint(test)
    np.testing.assert_array_equal(episode_seeds(0, "train", 3, 5), episode_seeds(0, "train", 3, 5))
    assert not np.array_equal(episode_seeds(0, "train", 3, 5), episode_seeds(0, "train", 4, 5))
    assert not np.array_equal(episode_seeds(0, "test", 0, 5), episode_seeds(1, "test", 0, 5))


def _population(n_in: int, n_out: int, P: int, seed: int = 0) -> tuple[TreeLayout, np.ndarray]:
    rng = np.random.default_rng(seed)
    tree = Tree.complete(2, n_in, n_out, "linear", rng, 1.0)
    return TreeLayout.of(tree), rng.normal(size=(P, tree.n_weights))


def reference_return(env_id: str, layout: TreeLayout, w: np.ndarray, seed: int) -> tuple[float, int]:
    """Algorithm 1 written plainly with the pointer-based tree, one episode."""
    from tree_es.models import TreeModel  # noqa: F401
    from tree_es.policy import Adapter

    rng = np.random.default_rng(0)
    tree = Tree.complete(layout.depth, layout.n_inputs, layout.n_outputs, layout.leaf, rng)
    tree.set_weights(w)
    env = gym.make(env_id)
    adapter = Adapter.for_env(env, env_id, layout.leaf)
    obs, _ = env.reset(seed=int(seed))
    score, steps, done = 0.0, 0, False
    while not done:
        out = tree.activate(adapter.inputs(obs))
        action = adapter.actions(out[None])[0]
        obs, r, term, trunc, _ = env.step(int(action) if adapter.discrete else action.astype(np.float32))
        score += r
        steps += 1
        done = term or trunc
    return score, steps


@pytest.mark.parametrize("env_id", ["CartPole-v1", "LunarLander-v3", "Pendulum-v1"])
def test_lockstep_equals_plain_algorithm_1(env_id: str) -> None:
    env = gym.make(env_id)
    n_in = env.observation_space.shape[0]
    n_out = env.action_space.n if hasattr(env.action_space, "n") else env.action_space.shape[0]
    layout, W = _population(n_in, n_out, 3)
    seeds = episode_seeds(0, "train", 1, 2)
    with Evaluator(env_id, {}) as ev:
        ep = ev.episodes(layout, W, seeds)
    for p in range(3):
        for e in range(2):
            r, n = reference_return(env_id, layout, W[p], seeds[e])
            assert ep.returns[p, e] == r and ep.lengths[p, e] == n


def test_two_workers_equal_one() -> None:
    layout, W = _population(8, 4, 6, seed=1)
    seeds = episode_seeds(5, "train", 1, 3)
    with Evaluator("LunarLander-v3", {}, workers=1) as one, Evaluator("LunarLander-v3", {}, workers=2) as two:
        a = one.episodes(layout, W, seeds)
        b = two.episodes(layout, W, seeds)
    np.testing.assert_array_equal(a.returns, b.returns)
    np.testing.assert_array_equal(a.lengths, b.lengths)


def test_nsteps_limits_episodes() -> None:
    layout, W = _population(4, 2, 2)
    ep = GymRunner("CartPole-v1", {}, nsteps=3).run(layout, W, np.array([1, 2]))
    assert ep.lengths.max() <= 3


class NaNReward(gym.Wrapper):
    def step(self, action):  # type: ignore[no-untyped-def]
        obs, r, te, tr, info = self.env.step(action)
        return obs, float("nan"), te, tr, info


def test_nonfinite_reward_gets_worst_fitness(monkeypatch: pytest.MonkeyPatch) -> None:
    runner = GymRunner("CartPole-v1", {})
    monkeypatch.setattr(runner, "_new_env", lambda: NaNReward(gym.make("CartPole-v1")))
    runner.envs = []
    layout, W = _population(4, 2, 2)
    ep = runner.run(layout, W, np.array([1, 2])).reshape(2, 1)
    f, broken = fitness(ep)
    assert broken.all() and np.isneginf(f).all()
    assert (ep.lengths == 1).all()  # the episode stops at the first bad value


class Exploding(gym.Wrapper):
    def step(self, action):  # type: ignore[no-untyped-def]
        if getattr(self, "_n", 0) >= 2:
            raise RuntimeError("physics blew up")
        self._n = getattr(self, "_n", 0) + 1
        return self.env.step(action)


def test_env_that_raises_in_step_names_env_seed_and_step(monkeypatch: pytest.MonkeyPatch) -> None:
    from tree_es.fitness import EnvError

    runner = GymRunner("CartPole-v1", {})
    monkeypatch.setattr(runner, "_new_env", lambda: Exploding(gym.make("CartPole-v1")))
    runner.envs = []
    layout, W = _population(4, 2, 1)
    with pytest.raises(
        EnvError, match=r"CartPole-v1: step\(\) raised RuntimeError: physics blew up \(episode seed 7, step 2\)"
    ):
        runner.run(layout, W, np.array([7]))


def test_walker_episodes_do_not_depend_on_what_the_env_ran_before() -> None:
    # gymnasium's BipedalWalker keeps its Box2D world across reset(): reused envs gave
    # -143.77 over 278 steps where a fresh env gives -145.35 over 282 (row 15 below)
    rng = np.random.default_rng(0)
    tree = Tree.complete(3, 24, 4, "linear", rng, 0.1)
    layout = TreeLayout.of(tree)
    W = tree.get_weights() + 0.5 * rng.standard_normal((8, tree.n_weights))
    seeds = episode_seeds(0, "train", 1, 2)
    runner = GymRunner("BipedalWalker-v3", {})
    rows_w, rows_s = np.repeat(W, 2, axis=0), np.tile(seeds, 8)
    first = runner.run(layout, rows_w, rows_s)
    again = runner.run(layout, rows_w[::-1], rows_s[::-1])  # the same episodes on envs with a past
    np.testing.assert_array_equal(first.returns, again.returns[::-1])
    np.testing.assert_array_equal(first.lengths, again.lengths[::-1])
    with Evaluator("BipedalWalker-v3", {}, workers=2) as ev:
        np.testing.assert_array_equal(ev.episodes(layout, W, seeds).returns, first.returns.reshape(8, 2))


# ---- the lockstep bookkeeping, the gymnasium runner and the evaluator, pinned (issue 16) ---------
def _plain(
    env_id: str,
    layout: object,
    w: np.ndarray,
    seed: int,
    *,
    kwargs: dict | None = None,
    leaf: str = "linear",
    scaling: str = "none",
    wrappers: tuple = (),
    nsteps: int = 0,
) -> tuple[float, int, np.ndarray, np.ndarray]:
    """One episode written plainly: return, length, sum and sum of squares of the observations acted on."""
    from tree_es.models import batched
    from tree_es.policy import Adapter, make_env

    env = make_env(env_id, kwargs or {}, wrappers=wrappers)
    adapter = Adapter.for_env(env, env_id, leaf, scaling)
    model = batched(layout, w[None])
    obs, _ = env.reset(seed=int(seed))
    ret, n = 0.0, 0
    total, squares = np.zeros(adapter.n_inputs), np.zeros(adapter.n_inputs)
    while True:
        o = np.asarray(obs, dtype=np.float64)
        total += o
        squares += o * o
        a = adapter.actions(model.forward(adapter.inputs(o[None])))[0]
        obs, r, term, trunc, _ = env.step(int(a) if adapter.discrete else a.astype(env.action_space.dtype))
        ret += r
        n += 1
        if term or trunc or n == nsteps:
            return ret, n, total, squares


def _cartpole_adapter() -> object:
    from tree_es.policy import Adapter

    return Adapter.for_env(gym.make("CartPole-v1"), "CartPole-v1")


def test_control_counts_steps_against_its_limit() -> None:
    from tree_es.runners import Aborted, Control

    c = Control()  # the multiprocessing module's shared values when no context is given
    c.tick(10**9)  # a fresh control has no limit
    c.begin()  # nor one begun without a limit
    c.tick(10**9)
    c.begin(10)
    c.tick(6)
    c.tick(4)  # exactly the limit is not past it
    with pytest.raises(Aborted, match=r"evaluation aborted \(budget\)"):
        c.tick(1)
    c.begin(-5)  # a negative limit is none
    c.tick(10**9)
    assert not c.stopped
    c.stop()
    assert c.stopped
    c.begin(0)  # a pending stop stays pending
    with pytest.raises(Aborted, match=r"evaluation aborted \(signal\)"):
        c.tick(0)
    c.clear()
    assert not c.stopped
    c.tick(1)


def test_row_source_hands_out_each_row_once_in_order() -> None:
    import multiprocessing

    from tree_es.runners import RowSource

    assert RowSource(5).target == 5 and RowSource(5, 2).target == 2
    assert RowSource(5, 1).target == 1 and RowSource(5, 0).target == 1
    s = RowSource(5, 2)
    none = s.take(0)
    assert none.dtype == np.intp and none.shape == (0,)
    assert np.arange(5)[none].size == 0  # row indices, usable as such even when empty
    assert s.take(3).tolist() == [0, 1, 2]
    assert s.take(-1).tolist() == []
    assert s.take(5).tolist() == [3, 4]
    assert s.take(1).tolist() == []
    counter = multiprocessing.get_context("spawn").Value("q", 0)
    a, b = RowSource(5, 2, counter), RowSource(5, 2, counter)
    assert a.take(2).tolist() == [0, 1] and b.take(2).tolist() == [2, 3] and a.take(2).tolist() == [4]
    assert b.take(2).tolist() == [] and counter.value == 5


def test_row_source_hands_out_episode_major() -> None:
    import multiprocessing

    from tree_es.runners import RowSource

    # 3 individuals x 2 episodes: row k = individual k // 2 on seed k % 2
    s = RowSource(6, 2, episodes=2)
    assert s.take(2).tolist() == [0, 2] and s.take(3).tolist() == [4, 1, 3] and s.take(9).tolist() == [5]
    assert s.take(1).tolist() == []
    counter = multiprocessing.get_context("spawn").Value("q", 0)
    a, b = RowSource(6, 2, counter, 3), RowSource(6, 2, counter, 3)
    assert a.take(2).tolist() == [0, 3] and b.take(3).tolist() == [1, 4, 2] and a.take(2).tolist() == [5]
    assert RowSource(5, 2, episodes=2).order(5, 2) is None  # not (P, E): row order
    assert RowSource(4, episodes=1).take(4).tolist() == [0, 1, 2, 3]


def test_episodes_obs_moments_need_both_sums() -> None:
    from tree_es.runners import Episodes

    ep = Episodes(np.zeros(2), np.ones(2, dtype=np.int64), np.zeros(2, bool), None, np.ones((2, 3)), None)
    assert ep.obs_moments() is None


def test_lockstep_books_returns_lengths_visits_and_observations_of_rows_that_end_and_join() -> None:
    from tree_es.compiled import BatchedTree
    from tree_es.runners.lockstep import Lockstep

    layout, W = _population(4, 2, 4, seed=2)
    adapter = _cartpole_adapter()
    loop = Lockstep(layout, W, adapter, np.int64, count=True, collect=True)
    rng = np.random.default_rng(3)
    seen: dict[int, list[np.ndarray]] = {0: [], 1: [], 2: []}

    def act(obs: np.ndarray) -> None:
        acts = loop.actions(obs)
        rows = loop.live.tolist()
        expect = adapter.actions(BatchedTree(layout, W[rows]).forward(obs)).tolist()
        assert type(acts) is list and acts == expect  # Python ints for a Discrete space
        for k, o in zip(rows, obs):
            seen[k].append(o)

    loop.join(np.array([0, 1]))
    act(rng.normal(size=(2, 4)))
    assert loop.end_step(rng.normal(size=(2, 4)), np.array([1.0, 2.0]), []) is None
    act(rng.normal(size=(2, 4)))
    np.testing.assert_array_equal(loop.end_step(rng.normal(size=(2, 4)), np.array([10.0, 20.0]), [1]), [True, False])
    loop.join(np.array([2]))
    np.testing.assert_array_equal(loop.steps, [2, 0])
    act(rng.normal(size=(2, 4)))
    broken = rng.normal(size=(2, 4))
    broken[1, 3] = np.nan  # row 2 sees a NaN: it ends, marked, row 0 goes on
    np.testing.assert_array_equal(loop.end_step(broken, np.array([100.0, 200.0]), []), [True, False])
    act(rng.normal(size=(1, 4)))
    np.testing.assert_array_equal(loop.end_step(rng.normal(size=(1, 4)), np.array([1000.0]), [0]), [False])
    assert loop.live.size == 0
    np.testing.assert_array_equal(loop.taken(), [0, 1, 2])
    ep = loop.episodes()
    np.testing.assert_array_equal(ep.returns, [1111.0, 22.0, 200.0, 0.0])
    np.testing.assert_array_equal(ep.lengths, [4, 2, 1, 0])
    np.testing.assert_array_equal(ep.nonfinite, [False, False, True, False])
    assert ep.lengths.dtype == np.int64 and ep.counts.dtype == np.int64
    for k, obs in seen.items():
        counts = np.zeros((1, layout.n_nodes), dtype=np.int64)
        for o in obs:
            BatchedTree(layout, W[[k]]).forward(o[None], counts)
        np.testing.assert_array_equal(ep.counts[k], counts[0])
        np.testing.assert_array_equal(ep.obs_sum[k], np.sum(obs, axis=0))
        np.testing.assert_array_equal(ep.obs_sq[k], np.sum(np.square(obs), axis=0))
    assert not ep.counts[3].any() and not ep.obs_sum[3].any() and not ep.obs_sq[3].any()


def test_lockstep_defaults_count_nothing_and_limit_nothing() -> None:
    from tree_es.runners.lockstep import Lockstep

    layout, W = _population(4, 2, 2)
    loop = Lockstep(layout, W, _cartpole_adapter(), np.int64, count=False)
    none = loop.taken()
    assert none.dtype == np.intp and none.shape == (0,)
    loop.join(np.array([0, 1]))
    obs = np.zeros((2, 4))
    for _ in range(5):
        loop.actions(obs)
        assert loop.end_step(obs, np.ones(2), []) is None  # no step limit
    ep = loop.episodes()
    assert ep.counts is None and ep.obs_sum is None and ep.obs_sq is None


@pytest.mark.parametrize(("nsteps", "lengths"), [(-1, [0, 0]), (0, [0, 0]), (1, [1, 1]), (2, [2, 2])])
def test_lockstep_step_limit_counts_from_each_rows_start(nsteps: int, lengths: list[int]) -> None:
    from tree_es.runners.lockstep import Lockstep

    layout, W = _population(4, 2, 2)
    loop = Lockstep(layout, W, _cartpole_adapter(), np.int64, count=False, nsteps=nsteps)
    loop.join(np.array([0, 1]))
    obs = np.zeros((2, 4))
    loop.actions(obs)
    loop.end_step(obs, np.ones(2), [])
    if loop.live.size:
        loop.actions(obs[: loop.live.size])
        loop.end_step(obs[: loop.live.size], np.ones(loop.live.size), [])
    np.testing.assert_array_equal(loop.episodes().lengths, lengths)


def test_lockstep_joined_late_row_meets_the_limit_after_its_own_steps() -> None:
    from tree_es.runners.lockstep import Lockstep

    layout, W = _population(4, 2, 2)
    loop = Lockstep(layout, W, _cartpole_adapter(), np.int64, count=False, nsteps=2)
    loop.join(np.array([0]))
    loop.actions(np.zeros((1, 4)))
    assert loop.end_step(np.zeros((1, 4)), np.ones(1), []) is None
    loop.join(np.array([1]))
    loop.actions(np.zeros((2, 4)))
    np.testing.assert_array_equal(loop.end_step(np.zeros((2, 4)), np.ones(2), []), [False, True])
    loop.actions(np.zeros((1, 4)))
    np.testing.assert_array_equal(loop.end_step(np.zeros((1, 4)), np.ones(1), []), [False])
    np.testing.assert_array_equal(loop.episodes().lengths, [2, 2])


def test_lockstep_runs_an_mlp_which_has_no_nodes_to_count() -> None:
    from tree_es.models import BatchedMLP, MLPLayout
    from tree_es.runners.lockstep import Lockstep

    layout = MLPLayout((4, 3, 2))
    W = np.random.default_rng(4).normal(size=(3, layout.n_weights))
    adapter = _cartpole_adapter()
    loop = Lockstep(layout, W, adapter, np.int64, count=True)
    loop.join(np.array([0, 1, 2]))
    obs = np.random.default_rng(5).normal(size=(3, 4))
    assert loop.actions(obs) == adapter.actions(BatchedMLP(layout, W).forward(obs)).tolist()
    np.testing.assert_array_equal(loop.end_step(obs, np.ones(3), [1]), [True, False, True])
    assert loop.actions(obs[[0, 2]]) == adapter.actions(BatchedMLP(layout, W[[0, 2]]).forward(obs[[0, 2]])).tolist()
    assert loop.end_step(obs[[0, 2]], np.ones(2), [0, 1]) is not None
    ep = loop.episodes()
    assert ep.counts is None
    np.testing.assert_array_equal(ep.lengths, [2, 1, 2])


def test_lockstep_twin_books_its_own_rows_into_the_same_results() -> None:
    from tree_es.compiled import BatchedTree
    from tree_es.runners.lockstep import Lockstep

    layout, W = _population(4, 2, 3, seed=6)
    adapter = _cartpole_adapter()
    a = Lockstep(layout, W, adapter, np.int64, count=True, collect=True)
    a.join(np.array([0, 1]))
    o = np.random.default_rng(7).normal(size=(2, 4))
    a.actions(o)
    a.end_step(o, np.array([1.0, 2.0]), [])
    b = a.twin()
    assert b.t == 0 and b.live.size == 0 and b.ret.size == 0 and b.start.size == 0 and b.policy is None
    assert b.live_counts.shape == (0, layout.n_nodes) and b.live_sum.shape == (0, 4) and b.live_sq.shape == (0, 4)
    assert a.t == 1 and a.live.tolist() == [0, 1] and a.ret.tolist() == [1.0, 2.0]
    b.join(np.array([2]))
    p = np.random.default_rng(8).normal(size=(1, 4))
    assert b.actions(p) == adapter.actions(BatchedTree(layout, W[[2]]).forward(p)).tolist()
    np.testing.assert_array_equal(b.end_step(p, np.array([5.0]), [0]), [False])
    a.actions(o)
    a.end_step(o, np.array([10.0, 20.0]), [0, 1])
    ep = a.episodes()  # both write into the same arrays
    assert b.episodes().returns is ep.returns
    np.testing.assert_array_equal(ep.returns, [11.0, 22.0, 5.0])
    np.testing.assert_array_equal(ep.lengths, [2, 2, 1])
    counts = np.zeros((1, layout.n_nodes), dtype=np.int64)
    BatchedTree(layout, W[[2]]).forward(p, counts)
    np.testing.assert_array_equal(ep.counts[2], counts[0])
    np.testing.assert_array_equal(ep.obs_sum[2], p[0])
    np.testing.assert_array_equal(ep.obs_sq[2], p[0] * p[0])
    np.testing.assert_array_equal(ep.obs_sum[0], 2 * o[0])
    np.testing.assert_array_equal(a.taken(), [0, 1, 2])  # one record of the rows started, as the runner returns it
    np.testing.assert_array_equal(b.taken(), [0, 1, 2])


def _hand_adapter(mid: list[float], half: list[float], scaled: list[bool]) -> object:
    from tree_es.policy import Adapter

    return Adapter("hand", 3, 2, True, np.array(mid), np.array(half), np.array(scaled), None, None, False)


@pytest.mark.parametrize(
    ("mid", "half", "first"),
    [
        # unscaled dims at mid 0, half-width 1: one subtraction and one division over all dims
        ([2.0, 0.0, 0.0], [2.0, 1.0, 1.0], [0.5, 7.0, -0.5]),
        # otherwise the adapter's own mapping, which leaves the unscaled dims as they are
        ([2.0, 5.0, 0.0], [2.0, 1.0, 1.0], [0.5, 7.0, -0.5]),
        ([2.0, 1.0, 0.0], [2.0, 1.0, 1.0], [0.5, 7.0, -0.5]),
        ([2.0, 0.0, 0.0], [2.0, 3.0, 1.0], [0.5, 7.0, -0.5]),
        ([2.0, 0.0, 0.0], [2.0, 2.0, 1.0], [0.5, 7.0, -0.5]),
        ([0.0, 5.0, 0.0], [1.0, 1.0, 1.0], [3.0, 7.0, -0.5]),  # even when the scaled dims are at 0 and 1
    ],
)
def test_input_map_equals_the_adapters_inputs_bit_for_bit(
    mid: list[float], half: list[float], first: list[float]
) -> None:
    from tree_es.runners.lockstep import _input_map

    adapter = _hand_adapter(mid, half, [True, False, True])
    obs = np.array([[3.0, 7.0, -0.5], [-1.0, 0.25, np.inf], [np.nan, -0.0, 2.0]])
    np.testing.assert_array_equal(_input_map(adapter)(obs), adapter.inputs(obs))
    assert _input_map(adapter)(obs)[0].tolist() == first


def test_input_map_of_unscaled_observations_is_the_observations() -> None:
    from tree_es.policy import Adapter
    from tree_es.runners.lockstep import _input_map

    obs = np.array([[3.0, 7.0, -0.5, 1.0]])
    assert _input_map(_cartpole_adapter())(obs) is obs
    bounds = Adapter.for_env(gym.make("CartPole-v1"), "CartPole-v1", "linear", "bounds")  # x and angle scaled
    np.testing.assert_array_equal(
        _input_map(bounds)(obs), [[3.0 / bounds.obs_half[0], 7.0, -0.5 / bounds.obs_half[2], 1.0]]
    )


def test_action_map_gives_python_ints_or_arrays_of_the_action_dtype() -> None:
    from tree_es.runners.lockstep import _action_map

    adapter = _cartpole_adapter()
    out = np.array([[0.0, 1.0], [2.0, -1.0]])
    acts = _action_map(adapter, np.int64)(out)
    assert type(acts) is list and acts == [1, 0] and all(type(a) is int for a in acts)
    arr = _action_map(adapter, np.int32, arrays=True)(out)
    assert arr.dtype == np.int32 and arr.tolist() == [1, 0]


def test_gym_runner_kwargs_scaling_and_perceptron_leaves_follow_the_plain_loop() -> None:
    rng = np.random.default_rng(9)
    tree = Tree.complete(1, 3, 1, "perceptron", rng, 1.0)
    layout = TreeLayout.of(tree)
    W = tree.get_weights() + rng.normal(size=(2, tree.n_weights))
    runner = GymRunner("Pendulum-v1", {"g": 2.0}, nsteps=15, obs_scaling="bounds")
    ep = runner.run(layout, W, np.array([4, 5]), collect=True)
    for k, seed in enumerate([4, 5]):
        r, n, total, squares = _plain(
            "Pendulum-v1", layout, W[k], seed, kwargs={"g": 2.0}, leaf="perceptron", scaling="bounds", nsteps=15
        )
        assert ep.returns[k] == r and ep.lengths[k] == n == 15
        np.testing.assert_array_equal(ep.obs_sum[k], total)
        np.testing.assert_array_equal(ep.obs_sq[k], squares)
    # the same weights on the default gravity and unscaled inputs give other returns
    assert GymRunner("Pendulum-v1", {}, nsteps=15).run(layout, W, np.array([4, 5])).returns[0] != ep.returns[0]


def test_gym_runner_wrappers_and_mlp_follow_the_plain_loop() -> None:
    from tree_es.models import MLPLayout

    runner = GymRunner("CartPole-v1", {}, wrappers=("TimeAwareObservation",))
    assert runner.obs_space.shape == (5,)
    layout = MLPLayout((5, 3, 2))
    W = np.random.default_rng(10).normal(size=(2, layout.n_weights))
    ep = runner.run(layout, W, np.array([1, 2]), count=True, collect=True)
    assert ep.counts is None
    for k, seed in enumerate([1, 2]):
        r, n, total, squares = _plain("CartPole-v1", layout, W[k], seed, wrappers=("TimeAwareObservation",))
        assert ep.returns[k] == r and ep.lengths[k] == n
        np.testing.assert_array_equal(ep.obs_sum[k], total)
        np.testing.assert_array_equal(ep.obs_sq[k], squares)


def test_gym_runner_keeps_target_rows_live_and_reuses_its_envs() -> None:
    from tree_es.runners import RowSource

    runner = GymRunner("CartPole-v1", {})
    assert runner.fresh is False and len(runner.envs) == 1
    probe = runner.envs[0]
    assert runner.episode_env() is probe  # an idle env is reused
    runner.release(probe)
    layout, W = _population(4, 2, 5, seed=3)
    seeds = np.arange(10, 15)
    rows, ep = runner.run_rows(layout, W, seeds, False, RowSource(5, 2))
    np.testing.assert_array_equal(rows, np.arange(5))
    assert ep.obs_sum is None and ep.obs_sq is None and ep.counts is None
    assert len(runner.envs) == 2 and runner.envs[0] is not runner.envs[1]  # two live at a time, all handed back
    for k in range(5):
        r, n, _, _ = _plain("CartPole-v1", layout, W[k], seeds[k])
        assert ep.returns[k] == r and ep.lengths[k] == n
    runner.close()
    runner.close()
    assert runner.envs == []
    np.testing.assert_array_equal(runner.run(layout, W, seeds).returns, ep.returns)  # new envs after close


def test_only_envs_that_keep_their_world_get_a_fresh_env_per_episode() -> None:
    assert GymRunner("BipedalWalker-v3", {}).fresh is True
    assert GymRunner("LunarLander-v3", {}).fresh is False
    assert GymRunner("CartPole-v1", {}).fresh is False


def test_fitness_of_infinite_returns_warns_of_nothing() -> None:
    import warnings

    from tree_es.runners import Episodes

    ep = Episodes(
        np.array([[np.inf, -np.inf], [1.0, 2.0]]),
        np.ones((2, 2), dtype=np.int64),
        np.array([[True, True], [False, False]]),
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        f, broken = fitness(ep)
    np.testing.assert_array_equal(f, [-np.inf, 1.5])
    np.testing.assert_array_equal(broken, [True, False])


def test_merge_takes_each_row_from_the_process_that_ran_it() -> None:
    from tree_es.fitness import _merge
    from tree_es.runners import Episodes

    def part(rows: list[int], scale: float) -> tuple[np.ndarray, Episodes]:
        K = 4
        return np.array(rows), Episodes(
            np.arange(K) * scale,
            np.arange(K, dtype=np.int64) + int(scale),
            np.arange(K) % 2 == 1,
            np.arange(2 * K, dtype=np.int64).reshape(K, 2) * int(scale),
            np.full((K, 3), scale),
            np.full((K, 3), scale * scale),
        )

    m = _merge([part([0, 3], 10.0), part([1], 100.0), part([2], 1000.0)], 4)
    np.testing.assert_array_equal(m.returns, [0.0, 100.0, 2000.0, 30.0])
    np.testing.assert_array_equal(m.lengths, [10, 101, 1002, 13])
    np.testing.assert_array_equal(m.nonfinite, [False, True, False, True])
    np.testing.assert_array_equal(m.counts, [[0, 10], [200, 300], [4000, 5000], [60, 70]])
    np.testing.assert_array_equal(m.obs_sum[:, 0], [10.0, 100.0, 1000.0, 10.0])
    np.testing.assert_array_equal(m.obs_sq[:, 2], [100.0, 1e4, 1e6, 100.0])
    assert m.lengths.dtype == np.int64 and m.nonfinite.dtype == bool and m.counts.dtype == np.int64
    bare = Episodes(np.zeros(12), np.zeros(12, dtype=np.int64), np.zeros(12, bool))
    with pytest.raises(RuntimeError, match=r"^rows \[1, 2, 3, 4, 5, 6, 7, 8, 9, 10\] were not evaluated$"):
        _merge([(np.array([0]), bare)], 12)


def test_evaluator_defaults_one_process_no_counts_no_sums() -> None:
    layout, W = _population(4, 2, 2)
    seeds = np.array([3, 4])
    with Evaluator("CartPole-v1", {}) as ev:
        assert ev.workers == 1 and ev.pool is None and ev.backend == "gymnasium"
        ep = ev.episodes(layout, W, seeds)
    assert ep.counts is None and ep.obs_sum is None and ep.obs_sq is None
    assert ep.returns[1, 0] == _plain("CartPole-v1", layout, W[1], 3)[0]
    with Evaluator("CartPole-v1", {}, workers=0, wrappers=("TimeAwareObservation",)) as ev:
        assert ev.workers == 1 and ev.runner.obs_space.shape == (5,)


def test_evaluator_pool_is_spawned_with_one_process_fewer() -> None:
    ev = Evaluator("CartPole-v1", {}, workers=2)  # no process starts before the first call
    assert ev.pool._max_workers == 1 and ev.pool._mp_context.get_start_method() == "spawn"
    assert ev.counter.value == 0
    ev.close()
    assert ev.pool is None
    ev.close()  # closing twice is harmless


class _InProcessPool:
    """Stands in for the worker pool: runs each submitted call in this process, at submit
    (`eager`: the worker takes rows first) or when its result is asked for."""

    def __init__(self, eager: bool) -> None:
        self.eager = eager
        self.calls: list[tuple] = []

    def submit(self, fn, *args):  # type: ignore[no-untyped-def]
        from concurrent.futures import Future

        self.calls.append((fn, *args))
        if not self.eager:
            return type("Lazy", (), {"result": lambda _self: fn(*args)})()
        f: Future = Future()
        f.set_result(fn(*args))
        return f

    def shutdown(self, cancel_futures: bool = False) -> None:
        pass


@pytest.mark.parametrize("eager", [False, True])
def test_evaluator_shares_rows_with_a_worker_that_keeps_target_rows_live(
    eager: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    from tree_es import fitness as fit

    layout, W = _population(4, 2, 3, seed=4)
    seeds = np.array([21, 22])
    with Evaluator("CartPole-v1", {}) as one:
        ref = one.episodes(layout, W, seeds, count=True, collect=True)
    ev = Evaluator("CartPole-v1", {}, workers=2)
    ev.pool.shutdown()
    ev.pool = pool = _InProcessPool(eager)
    worker = GymRunner("CartPole-v1", {})
    worker.control = ev.control
    monkeypatch.setattr(fit, "_WORKER_RUNNER", worker)
    monkeypatch.setattr(fit, "_WORKER_COUNTER", ev.counter)
    ep = ev.episodes(layout, W, seeds, count=True, collect=True)
    for name in ("returns", "lengths", "nonfinite", "counts", "obs_sum", "obs_sq"):
        np.testing.assert_array_equal(getattr(ep, name), getattr(ref, name), err_msg=name)
    assert ep.lengths.dtype == np.int64 and ep.nonfinite.dtype == bool and ep.counts.dtype == np.int64
    assert len(pool.calls) == 1
    fn, *args = pool.calls[0]
    assert fn is fit._worker_share and args[3:] == [
        True,
        3,
        True,
        None,
    ]  # count, target = ceil(0.75 * 6 / 2), collect, shaping
    busy, idle = (worker, ev.runner) if eager else (ev.runner, worker)
    assert len(busy.envs) == 3 and len(idle.envs) == 1  # the process that ran the rows kept 3 live
    ev.close()


def test_evaluator_checks_the_exact_total_when_the_shared_count_missed_steps(monkeypatch: pytest.MonkeyPatch) -> None:
    from tree_es import fitness as fit
    from tree_es.fitness import Aborted

    layout, W = _population(4, 2, 2, seed=5)
    seeds = np.array([31, 32])
    ev = Evaluator("CartPole-v1", {}, workers=2)
    ev.pool.shutdown()
    ev.pool = _InProcessPool(eager=True)
    monkeypatch.setattr(fit, "_WORKER_RUNNER", GymRunner("CartPole-v1", {}))  # its steps are never counted
    monkeypatch.setattr(fit, "_WORKER_COUNTER", ev.counter)
    total = int(ev.episodes(layout, W, seeds).lengths.sum())
    with pytest.raises(Aborted, match=r"evaluation aborted \(budget\)"):
        ev.episodes(layout, W, seeds, step_limit=total - 1)
    assert int(ev.episodes(layout, W, seeds, step_limit=total).lengths.sum()) == total
    ev.close()


def test_worker_share_runs_the_rows_left_on_the_shared_counter(monkeypatch: pytest.MonkeyPatch) -> None:
    import multiprocessing

    from tree_es import fitness as fit
    from tree_es.fitness import Aborted, _worker_share
    from tree_es.runners import Control

    layout, W = _population(4, 2, 2, seed=7)
    seeds = np.array([41, 42])
    counter = multiprocessing.get_context("spawn").Value("q", 1)  # another process took row 0
    runner = GymRunner("CartPole-v1", {})
    monkeypatch.setattr(fit, "_WORKER_RUNNER", runner)
    monkeypatch.setattr(fit, "_WORKER_COUNTER", counter)
    rows, ep = _worker_share(layout, W, seeds, True, 2, True)
    np.testing.assert_array_equal(rows, [2, 1, 3])  # episode-major: individual 1's first episode next
    assert counter.value == 4 and len(runner.envs) == 2
    ref = GymRunner("CartPole-v1", {}).run(layout, np.repeat(W, 2, axis=0), np.tile(seeds, 2), True, True)
    for name in ("returns", "lengths", "counts", "obs_sum", "obs_sq"):
        np.testing.assert_array_equal(getattr(ep, name)[1:], getattr(ref, name)[1:], err_msg=name)
        assert not getattr(ep, name)[0].any()
    counter.value = 3
    rows, ep = _worker_share(layout, W, seeds, False, 2)
    np.testing.assert_array_equal(rows, [3])
    assert ep.counts is None and ep.obs_sum is None and ep.obs_sq is None
    assert ep.returns[3] == ref.returns[3]
    runner.control = Control()
    runner.control.stop()
    counter.value = 0
    with pytest.raises(Aborted, match=r"evaluation aborted \(signal\)"):
        _worker_share(layout, W, seeds, False, 2)
    assert counter.value == 4  # drained: nobody starts another row of the aborted call


def test_worker_init_builds_the_workers_runner_and_ignores_signals(monkeypatch: pytest.MonkeyPatch) -> None:
    import multiprocessing
    import signal

    from tree_es import fitness as fit
    from tree_es.runners import Control

    monkeypatch.setattr(fit, "_WORKER_RUNNER", None)
    monkeypatch.setattr(fit, "_WORKER_COUNTER", None)
    counter = multiprocessing.get_context("spawn").Value("q", 0)
    control = Control()
    handlers = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        fit._worker_init(
            "gymnasium",
            "CartPole-v1",
            {"sutton_barto_reward": True},
            7,
            counter,
            "bounds",
            control,
            ("TimeAwareObservation",),
        )
        assert signal.getsignal(signal.SIGINT) == signal.SIG_IGN and signal.getsignal(signal.SIGTERM) == signal.SIG_IGN
    finally:
        for sig, handler in handlers.items():
            signal.signal(sig, handler)
    runner = fit._WORKER_RUNNER
    assert isinstance(runner, GymRunner) and runner.env_id == "CartPole-v1"
    assert runner.env_kwargs == {"sutton_barto_reward": True} and runner.nsteps == 7
    assert runner.obs_scaling == "bounds" and runner.wrappers == ("TimeAwareObservation",)
    assert runner.obs_space.shape == (5,) and runner.control is control and fit._WORKER_COUNTER is counter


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


def test_evaluator_adapter_is_the_leafs() -> None:
    from tree_es.fitness import Evaluator

    with Evaluator("Pendulum-v1", {}) as ev:
        assert ev.adapter("perceptron").rescale and not ev.adapter("linear").rescale
