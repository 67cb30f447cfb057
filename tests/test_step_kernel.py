"""The compiled lockstep step (src/tree_es/_step.c, `_step.Population`) gives the numpy
reference's results bit for bit.

Each test runs two locksteps on the same values, one with the compiled step and one with
numpy (`Lockstep.compiled` off), and compares the bytes: sums in numpy's order, the walk of
Algorithm 2, node visits, observation sums, the argmax and clip maps, and the booking of steps
(returns, rows ending by done, non-finite values and the step limit, their results, the rows
that go on moved to the front of every live array, the tree's weights included), then whole
evaluations on the gymnasium and envpool runners.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tree_es.compiled import TreeLayout
from tree_es.fitness import Evaluator, episode_seeds
from tree_es.functions import FUNCTIONS
from tree_es.policy import Adapter
from tree_es.runners import lockstep
from tree_es.runners.episodes import Control
from tree_es.tree import Tree

kernel = lockstep.kernel
needs_kernel = pytest.mark.skipif(kernel is None, reason="the C step kernel is not built (no compiler at install)")

#: how actions leave the lockstep: Python ints, int32, float32 clipped, float64 outputs mapped
KINDS = ("listed", "int32", "clip", "int64", "float64")
RESULTS = ("returns", "lengths", "nonfinite", "counts", "obs_sum", "obs_sq")
LIVE = ("live", "ret", "start", "live_counts", "live_sum", "live_sq")


def same_bytes(a: Any, b: Any) -> bool:
    if isinstance(a, list) or isinstance(b, list):
        return type(a) is type(b) and a == b
    if a is None or b is None:
        return a is b
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


@needs_kernel
def test_sum_in_numpys_order() -> None:
    """0.0 plus numpy's pairwise sum (8 accumulators up to 128 terms, halves beyond), on terms
    spread over 16 orders of magnitude so that any other order of additions shows: a one-leaf
    linear tree on inputs of 1.0 and a zero bias outputs the sum of its coefficients."""
    rng = np.random.default_rng(0)
    for d in [*range(1, 40), 63, 64, 65, 127, 128, 129, 255, 256, 300, 1000]:
        layout = TreeLayout.of(Tree.complete(0, d, 1, "linear", rng))
        W = rng.standard_normal((50, d + 1)) * 10.0 ** rng.uniform(-8, 8, size=(50, d + 1))
        W[:, -1] = 0.0
        W[0, :-1] = -0.0  # a sum of negative zeros is +0.0, as numpy's
        a, b = _pair(layout, W, "float64")
        X = np.ones((50, d))
        a.actions(X)  # builds the population
        got = np.empty((50, 1))
        a.population.act(X, X, got)  # the raw outputs
        b.actions(X)
        assert same_bytes(got, b.policy.forward(X)), d
        assert same_bytes(got[:, 0], np.add.reduce(W[:, :-1], -1) + W[:, -1]), d
    assert str(got[0, 0]) == "0.0"


def _pair(
    layout: TreeLayout, W: np.ndarray, kind: str, scaling: str = "none", nsteps: int = 0, leaf: str = "linear"
) -> tuple[lockstep.Lockstep, lockstep.Lockstep]:
    """Two locksteps over the same rows, visits and observation sums kept: compiled and numpy."""
    n_in, n_out = layout.n_inputs, layout.n_outputs
    obs_space = gym.spaces.Box(-2.0, 2.0, (n_in,), np.float64)
    discrete = kind in ("listed", "int32", "int64")
    act_space = gym.spaces.Discrete(n_out) if discrete else gym.spaces.Box(-0.5, 0.7, (n_out,), np.float32)
    adapter = Adapter.for_spaces("Test-v0", obs_space, act_space, leaf, scaling)
    act_dtype = {"listed": np.int64, "int32": np.int32, "int64": np.int64, "clip": np.float32}.get(kind, np.float64)
    pair = []
    for compiled in (True, False):
        lock = lockstep.Lockstep(layout, W, adapter, act_dtype, True, nsteps, kind != "listed", True, Control())
        lock.compiled = compiled
        lock.join(np.arange(W.shape[0]))
        pair.append(lock)
    return pair[0], pair[1]


def _population(depth: int, leaf: str, n_in: int, n_out: int, growths: int, seed: int, P: int) -> tuple:
    rng = np.random.default_rng(seed)
    tree = Tree.complete(depth, n_in, n_out, leaf, rng, 1.0)
    for _ in range(growths):
        tree.add_node(rng)
    W = tree.get_weights()[None, :] + rng.normal(size=(P, tree.n_weights)) * 2
    return TreeLayout.of(tree), W, rng


def _observations(rng: np.random.Generator, n: int, d: int) -> np.ndarray:
    """Observations over six orders of magnitude, with a NaN, an infinity and negative zeros."""
    X = rng.normal(size=(n, d)) * 10.0 ** rng.uniform(-3, 3, size=(n, d))
    if n > 3:
        X[1, 0], X[2, -1], X[3] = np.nan, np.inf, -0.0
    return X


def _same_state(a: lockstep.Lockstep, b: lockstep.Lockstep) -> None:
    assert a.t == b.t
    for name in LIVE:
        assert same_bytes(getattr(a, name), getattr(b, name)), name
    for name in RESULTS:
        assert same_bytes(getattr(a.results, name), getattr(b.results, name)), name
    if a.policy is not None or b.policy is not None:
        for x, y in zip(a.policy.row_arrays, b.policy.row_arrays):
            assert same_bytes(x, y)


def _steps(a: lockstep.Lockstep, b: lockstep.Lockstep, rng: np.random.Generator, single: bool) -> None:
    """Act and book three steps on both: rows ending by done (positions or a mask), by a NaN or an
    infinite reward, and (with a step limit) by the limit; every value compared after each."""
    d = a.n_inputs
    for step in range(3):
        n = a.live.size
        if not n:
            break
        X = _observations(rng, n, d) if step == 0 else rng.normal(size=(n, d))
        assert same_bytes(a.actions(X), b.actions(X))
        _same_state(a, b)
        obs = rng.normal(size=(n, d))
        obs[0, -1] = np.nan if step == 1 else obs[0, -1]
        rewards = rng.normal(size=n).astype(np.float32 if single else np.float64)
        rewards[-1] = np.inf if step == 2 and n > 1 else rewards[-1]
        ended: Any = [k for k in range(n) if rng.random() < 0.3]
        if step == 1:
            ended = np.isin(np.arange(n), ended)
        assert same_bytes(a.end_step(obs, rewards, ended), b.end_step(obs.copy(), rewards, ended))
        _same_state(a, b)


@needs_kernel
@settings(max_examples=80, deadline=None)
@given(
    st.integers(0, 4),
    st.sampled_from(list(FUNCTIONS)),
    st.integers(1, 30),
    st.integers(1, 5),
    st.integers(0, 4),
    st.integers(0, 2**31),
    st.sampled_from(KINDS),
    st.sampled_from(["none", "bounds"]),
    st.sampled_from([0, 1, 2]),
    st.booleans(),
)
def test_the_compiled_step_equals_numpy(
    depth: int,
    leaf: str,
    n_in: int,
    n_out: int,
    growths: int,
    seed: int,
    kind: str,
    scaling: str,
    nsteps: int,
    single: bool,
) -> None:
    """For every leaf type, size, action map, scaling and step limit: the same actions, visits,
    sums, returns, results and live rows, step after step, with float32 or float64 rewards."""
    layout, W, rng = _population(depth, leaf, n_in, n_out, growths, seed, 9)
    a, b = _pair(layout, W, kind, scaling, nsteps, leaf)
    _steps(a, b, rng, single)
    assert a.population is not None or a.policy is None
    assert b.population is None


@needs_kernel
@pytest.mark.parametrize("n_in", [1, 7, 8, 9, 16, 24, 127, 128, 129, 300])
def test_every_summation_branch(n_in: int) -> None:
    """Inputs of fewer than 8, 8 to 128 and more than 128 terms (numpy's three summation
    branches), with magnitudes over six orders, for linear leaves and every action map."""
    for kind in KINDS:
        layout, W, rng = _population(2, "linear", n_in, 3, 2, n_in, 16)
        a, b = _pair(layout, W, kind)
        _steps(a, b, rng, kind == "clip")


@needs_kernel
def test_the_maps_like_numpy_on_ties_nans_and_bounds() -> None:
    """Constant leaves give the outputs chosen here: argmax takes the first maximum and a NaN
    wins; the clip keeps NaN and rounds to float32 as `astype` does."""
    layout = TreeLayout.of(Tree.complete(0, 2, 3, "constant", np.random.default_rng(0), 1.0))
    W = np.array([[1.0, 2.0, 2.0], [np.nan, 5.0, 1.0], [3.0, np.nan, 4.0], [-7.0, 0.1 + 1e-12, 9.0]])
    X = np.zeros((4, 2))
    a, b = _pair(layout, W, "int32")
    assert a.actions(X).tolist() == [1, 0, 1, 2] and same_bytes(a.actions(X), b.actions(X))
    a, b = _pair(layout, W, "clip")
    clipped = a.actions(X)
    expected = np.float32([[0.7, 0.7, 0.7], [np.nan, 0.7, 0.7], [0.7, np.nan, 0.7], [-0.5, 0.1 + 1e-12, 0.7]])
    assert clipped.dtype == np.float32 and np.array_equal(clipped, expected, equal_nan=True)
    assert same_bytes(clipped, b.actions(X))


@needs_kernel
def test_the_population_refuses_what_it_cannot_read() -> None:
    """Wrong dtypes or sizes, a malformed structure: a ValueError naming the array, no crash."""
    assert kernel is not None
    layout, W, rng = _population(2, "linear", 4, 2, 0, 1, 3)
    lock, _ = _pair(layout, W, "int32")
    lock.actions(rng.normal(size=(3, 4)))
    pop, X = lock.population, rng.normal(size=(3, 4))
    with pytest.raises(ValueError, match="obs: expected 12 items of format 'd'"):
        pop.act(X.astype(np.float32), X, np.zeros(3, np.int32))
    with pytest.raises(ValueError, match="acts must be"):
        pop.act(X, X, np.zeros(3, np.int64))
    with pytest.raises(ValueError, match="rewards: expected 3 items"):
        pop.book(1, X, np.zeros(3, np.int64), np.zeros(3, bool), np.zeros(3, bool))
    with pytest.raises(ValueError, match="ended: expected 3 items"):
        pop.book(1, X, np.zeros(3), np.zeros(4, bool), np.zeros(3, bool))
    lock.policy.left = np.array([1, 0, -1, -1, -1, -1, -1], dtype=np.int64)  # a cycle
    with pytest.raises(ValueError, match="malformed tree structure"):
        kernel.Population(lock)
    lock.policy.left = lock.policy.right
    lock.live_counts = lock.live_counts[:, :2]
    with pytest.raises(ValueError, match="live_counts: expected"):
        kernel.Population(lock)


def test_keep_rows_moves_the_kept_rows_to_the_front_in_place() -> None:
    """The one aliasing rule of a step: the rows that go on, in order, at the front of the same
    memory, returned as leading views."""
    a, b = np.arange(10.0).reshape(5, 2), np.arange(5, dtype=np.int32)
    keep = np.array([False, True, True, False, True])
    ka, kb = lockstep.keep_rows(keep, (a, b))
    assert ka.tolist() == [[2, 3], [4, 5], [8, 9]] and kb.tolist() == [1, 2, 4]
    assert np.shares_memory(ka, a) and ka.ctypes.data == a.ctypes.data and kb.ctypes.data == b.ctypes.data


@needs_kernel
@pytest.mark.parametrize("compiled", [True, False])
def test_a_step_keeps_the_same_memory_either_way(compiled: bool) -> None:
    """With the compiled step and with numpy, the live arrays and the tree's weights after rows
    end are leading rows of the arrays they were before."""
    layout, W, rng = _population(2, "linear", 4, 2, 0, 1, 5)
    lock = _pair(layout, W, "int32")[0 if compiled else 1]
    lock.actions(rng.normal(size=(5, 4)))
    before = [x.ctypes.data for x in (lock.live, lock.ret, lock.live_sum, *lock.policy.row_arrays)]
    assert lock.end_step(rng.normal(size=(5, 4)), np.ones(5), [0, 3]) is not None
    after = [x.ctypes.data for x in (lock.live, lock.ret, lock.live_sum, *lock.policy.row_arrays)]
    assert after == before and lock.live.tolist() == [1, 2, 4] and lock.policy.P == 3


def _evaluations(env_id: str, backend: str, leaf: str, nsteps: int) -> object:
    rng = np.random.default_rng(11)
    n_in, n_out = {"LunarLander-v3": (8, 4), "BipedalWalker-v3": (24, 4)}[env_id]
    tree = Tree.complete(2, n_in, n_out, leaf, rng, 0.1)
    tree.add_node(rng)
    W = tree.get_weights()[None, :] + 0.5 * rng.standard_normal((5, tree.n_weights))
    with Evaluator(env_id, {}, nsteps, backend=backend) as ev:
        return ev.episodes(TreeLayout.of(tree), W, episode_seeds(2, "train", 1, 3), count=True, collect=True)


@needs_kernel
@pytest.mark.parametrize(
    ("env_id", "backend", "leaf", "nsteps"),
    [
        ("LunarLander-v3", "gymnasium", "linear", 0),
        ("LunarLander-v3", "envpool", "constant", 0),
        ("BipedalWalker-v3", "gymnasium", "perceptron", 120),
        ("BipedalWalker-v3", "envpool", "linear", 120),
    ],
)
def test_evaluations_equal_without_the_kernel(
    env_id: str, backend: str, leaf: str, nsteps: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Whole evaluations, every field: the kernel changes the speed, not one bit of a result."""
    if backend == "envpool":
        pytest.importorskip("envpool")
    ep = _evaluations(env_id, backend, leaf, nsteps)
    monkeypatch.setattr(lockstep, "kernel", None)
    ref = _evaluations(env_id, backend, leaf, nsteps)
    for field in RESULTS:
        assert same_bytes(getattr(ep, field), getattr(ref, field)), field
