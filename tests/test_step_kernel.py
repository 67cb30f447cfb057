"""The C step kernel (src/tree_es/_step.c) gives the numpy path's results bit for bit.

Each test runs the kernel and the numpy code it replaces (`compiled.kernel` set to None) on
the same values and compares the bytes: sums in numpy's order, the walk of Algorithm 2, node
visits, the argmax and clip maps, the returns and finiteness of a step, observation moments,
and whole evaluations on the gymnasium and envpool runners.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tree_es import compiled
from tree_es.compiled import ARGMAX, CLIP, RAW, BatchedTree, TreeLayout
from tree_es.fitness import Evaluator, episode_seeds
from tree_es.functions import FUNCTIONS
from tree_es.runners import lockstep
from tree_es.tree import Tree

kernel = compiled.kernel
needs_kernel = pytest.mark.skipif(kernel is None, reason="the C step kernel is not built (no compiler at install)")


def same_bytes(a: np.ndarray, b: np.ndarray) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


@needs_kernel
def test_sum_in_numpys_order() -> None:
    """0.0 plus numpy's pairwise sum (8 accumulators up to 128 terms, halves beyond), on terms
    spread over 16 orders of magnitude so that any other order of additions shows."""
    rng = np.random.default_rng(0)
    for d in [*range(1, 40), 63, 64, 65, 127, 128, 129, 255, 256, 300, 1000]:
        x = rng.standard_normal((50, d)) * 10.0 ** rng.uniform(-8, 8, size=(50, d))
        ref = np.add.reduce(x, -1)
        got = np.array([kernel.np_sum(d, np.ascontiguousarray(row)) for row in x])
        assert same_bytes(got, ref), d
    assert (
        str(kernel.np_sum(3, np.array([-0.0, -0.0, -0.0]))) == "0.0" == str(np.add.reduce(np.full((1, 3), -0.0), -1)[0])
    )


def _population(depth: int, leaf: str, n_in: int, n_out: int, growths: int, seed: int, P: int) -> tuple:
    rng = np.random.default_rng(seed)
    tree = Tree.complete(depth, n_in, n_out, leaf, rng, 1.0)
    for _ in range(growths):
        tree.add_node(rng)
    W = tree.get_weights()[None, :] + rng.normal(size=(P, tree.n_weights)) * 2
    return TreeLayout.of(tree), W, rng


@needs_kernel
@settings(max_examples=80, deadline=None)
@given(
    st.integers(0, 4),
    st.sampled_from(list(FUNCTIONS)),
    st.integers(1, 30),
    st.integers(1, 5),
    st.integers(0, 5),
    st.integers(0, 2**31),
    st.sampled_from([RAW, ARGMAX, CLIP]),
)
def test_act_equals_numpy(depth: int, leaf: str, n_in: int, n_out: int, growths: int, seed: int, mode: int) -> None:
    """`BatchedTree.act` with the kernel = without it, for every leaf type, mode and size, rows
    with NaN and infinite inputs included; node visits too."""
    layout, W, rng = _population(depth, leaf, n_in, n_out, growths, seed, 9)
    X = rng.normal(size=(9, n_in)) * 10.0 ** rng.uniform(-3, 3, size=(9, n_in))
    X[1, 0], X[2, -1], X[3] = np.nan, np.inf, -0.0
    low, high = -np.linspace(0.5, 1.5, n_out), np.linspace(0.5, 1.5, n_out)
    tree = BatchedTree(layout, W)
    counts = np.zeros((9, layout.n_nodes), dtype=np.int64)
    got = tree.act(X, counts, mode, low, high)
    with pytest.MonkeyPatch.context() as m:
        m.setattr(compiled, "kernel", None)
        ref_counts = np.zeros_like(counts)
        ref = tree.act(X, ref_counts, mode, low, high)
        forward = tree.forward(X)
    assert same_bytes(got, ref) and same_bytes(counts, ref_counts)
    if mode == RAW:
        assert same_bytes(got, forward)
    kept = tree.take(np.array([True, False] * 4 + [True]))  # the rows that go on, as in a lockstep
    assert same_bytes(kept.act(X[::2], None, mode, low, high), np.asarray(ref)[::2])


@needs_kernel
def test_act_maps_like_numpy_on_ties_nans_and_bounds(monkeypatch: pytest.MonkeyPatch) -> None:
    """Constant leaves give the outputs chosen here: argmax takes the first maximum and a NaN
    wins; the clip keeps NaN and rounds to float32 as `astype` does."""
    tree = Tree.complete(0, 2, 3, "constant", np.random.default_rng(0), 1.0)
    layout = TreeLayout.of(tree)
    W = np.array([[1.0, 2.0, 2.0], [np.nan, 5.0, 1.0], [3.0, np.nan, 4.0], [-7.0, 0.1 + 1e-12, 9.0]])
    X = np.zeros((4, 2))
    low, high = np.array([-1.0, -1.0, -1.0]), np.array([1.0, 1.0, 1.0])
    batched = BatchedTree(layout, W)
    assert batched.act(X, None, ARGMAX).tolist() == [1, 0, 1, 2]
    clipped = batched.act(X, None, CLIP, low, high)
    assert clipped.dtype == np.float32
    assert np.array_equal(
        clipped, np.float32([[1, 1, 1], [np.nan, 1, 1], [1, np.nan, 1], [-1, 0.1 + 1e-12, 1]]), equal_nan=True
    )
    with monkeypatch.context() as m:
        m.setattr(compiled, "kernel", None)
        assert same_bytes(batched.act(X, None, CLIP, low, high), clipped)


@needs_kernel
def test_kernel_refuses_arrays_it_cannot_read() -> None:
    """Wrong dtypes, sizes or a non-contiguous array: a ValueError naming the argument, no crash."""
    layout, W, rng = _population(2, "linear", 4, 2, 0, 1, 3)
    tree = BatchedTree(layout, W)
    X = rng.normal(size=(3, 4))
    with pytest.raises(ValueError, match="counts: expected 21 items of format 'q'"):
        tree.act(X, np.zeros((3, layout.n_nodes), dtype=np.int32))
    with pytest.raises(ValueError, match="counts: expected a C-contiguous writable array"):
        tree.act(X, np.zeros((layout.n_nodes, 3), dtype=np.int64).T)
    with pytest.raises(ValueError, match="X: expected 12 items"):
        tree.act(X[:, :3])
    with pytest.raises(ValueError, match="low: expected 2 items"):
        tree.act(X, None, CLIP, np.zeros(3), np.ones(3))


@needs_kernel
def test_book_and_moments_equal_numpy() -> None:
    """A step's rewards (float32 or float64) added to the returns, the finiteness test, and the
    observation sums, as numpy computes them."""
    rng = np.random.default_rng(3)
    obs = rng.normal(size=(6, 5)) * 1e3
    for rewards in (rng.normal(size=6), rng.normal(size=6).astype(np.float32)):
        ret, ref = rng.normal(size=6), None
        ref = ret.copy()
        ref += rewards
        assert kernel.book(6, obs.size, ret, rewards, obs) is True and same_bytes(ret, ref)
    ret = np.zeros(6)
    assert kernel.book(6, obs.size, ret, np.array([0, 0, np.inf, 0, 0, 0.0]), obs) is False
    bad = obs.copy()
    bad[4, 2] = np.nan
    assert kernel.book(6, bad.size, np.zeros(6), np.zeros(6), bad) is False
    s, q = rng.normal(size=(6, 5)), rng.normal(size=(6, 5))
    s_ref, q_ref = s + obs, q + obs * obs
    kernel.add_moments(obs.size, s, q, obs)
    assert same_bytes(s, s_ref) and same_bytes(q, q_ref)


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
    monkeypatch.setattr(compiled, "kernel", None)
    monkeypatch.setattr(lockstep, "kernel", None)
    ref = _evaluations(env_id, backend, leaf, nsteps)
    for field in ("returns", "lengths", "nonfinite", "counts", "obs_sum", "obs_sq"):
        assert same_bytes(getattr(ep, field), getattr(ref, field)), field


@pytest.mark.parametrize("built", [True, False])
def test_ended_rows_of_a_pool_step(built: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    """The positions of the rows that ended (done or truncated) when the pool answered in send
    order; None (reorder) when it did not, with the kernel and without it."""
    from tree_es.runners import envpool as backend

    if built and kernel is None:
        pytest.skip("the C step kernel is not built")
    if not built:
        monkeypatch.setattr(backend, "kernel", None)
    ids = np.array([0, 2, 3, 7], dtype=np.int32)
    done = np.array([False, True, False, False])
    trunc = np.array([False, False, False, True])
    assert list(backend._ended(ids.copy(), ids, done, trunc)) == [1, 3]
    assert list(backend._ended(ids.copy(), ids, done & False, trunc & False)) == []
    assert backend._ended(ids[[1, 0, 2, 3]], ids, done, trunc) is None


@needs_kernel
@pytest.mark.parametrize("n_in", [1, 7, 8, 9, 16, 24, 127, 128, 129, 300])
def test_act_equals_numpy_at_every_summation_branch(n_in: int) -> None:
    """Inputs of fewer than 8, 8 to 128 and more than 128 terms (numpy's three summation
    branches), with magnitudes over six orders, for linear leaves and every mode."""
    layout, W, rng = _population(2, "linear", n_in, 3, 2, n_in, 16)
    X = rng.normal(size=(16, n_in)) * 10.0 ** rng.uniform(-3, 3, size=(16, n_in))
    tree = BatchedTree(layout, W)
    for mode in (RAW, ARGMAX, CLIP):
        counts = np.zeros((16, layout.n_nodes), dtype=np.int64)
        got = tree.act(X, counts, mode, -np.ones(3), np.ones(3))
        with pytest.MonkeyPatch.context() as m:
            m.setattr(compiled, "kernel", None)
            ref_counts = np.zeros_like(counts)
            ref = tree.act(X, ref_counts, mode, -np.ones(3), np.ones(3))
        assert same_bytes(got, ref) and same_bytes(counts, ref_counts), mode


def _twin_locksteps(env_id: str, n: int) -> tuple[lockstep.Lockstep, lockstep.Lockstep, np.ndarray]:
    """Two locksteps in the same state after one `actions` call, with visits and moments kept."""
    from tree_es.runners.gym import GymRunner

    runner = GymRunner(env_id, {})
    adapter = runner.adapter("linear")
    discrete = adapter.discrete
    layout, W, rng = _population(2, "linear", adapter.n_inputs, adapter.n_outputs, 2, 5, n)
    obs0 = rng.normal(size=(n, adapter.n_inputs))
    locks = []
    for _ in range(2):
        lock = lockstep.Lockstep(
            layout, W, adapter, np.int32 if discrete else np.float32, True, 0, True, True, lockstep.Control()
        )
        lock.join(np.arange(n))
        lock.actions(obs0)
        locks.append(lock)
    runner.close()
    return locks[0], locks[1], rng


_STATE = (
    "returns",
    "lengths",
    "counts",
    "obs_sum",
    "obs_sq",
    "live",
    "ret",
    "start",
    "_live_counts",
    "_live_sum",
    "_live_sq",
)


@needs_kernel
@pytest.mark.parametrize("env_id", ["LunarLander-v3", "BipedalWalker-v3"])
def test_fast_step_equals_the_long_way(env_id: str) -> None:
    """`Lockstep.fast_step` = `end_step` then `actions` on the rows that go on: the ended rows'
    results, every live array, the actions, the step count, the ids kept; over three steps,
    the first ending two of six rows."""
    slow, fast, rng = _twin_locksteps(env_id, 6)
    ids = np.arange(6, dtype=np.int32)
    fast_ids = ids.copy()
    ends = [([1], [5]), ([], []), ([0], [])]
    for done_at, trunc_at in ends:
        n = slow.live.size
        o = (rng.normal(size=(n, slow.obs_sum.shape[1])) * 5).astype(np.float32)
        r = rng.normal(size=n).astype(np.float32)
        done, trunc = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
        done[done_at], trunc[trunc_at] = True, True
        obs = o.astype(np.float64)
        keep = slow.end_step(obs, r, (done | trunc).nonzero()[0])
        kept = obs if keep is None else obs[keep]
        ids = ids if keep is None else ids[keep]
        expected = slow.actions(kept)
        got = fast.fast_step(fast_ids[:n].copy(), fast_ids[:n], o, r, done, trunc)
        assert got is not None
        obs64, acts, m = got
        fast_ids = fast_ids[:m]
        assert m == kept.shape[0] and same_bytes(obs64, kept) and same_bytes(acts, expected)
        assert same_bytes(fast_ids, ids) and fast.t == slow.t
        for name in _STATE:
            assert same_bytes(getattr(fast, name), getattr(slow, name)), name
    assert fast.control._steps.value == slow.control._steps.value == 6 + 4 + 4


@needs_kernel
def test_fast_step_leaves_what_it_cannot_book_untouched() -> None:
    """A non-finite observation or reward, or a pool that answered out of order: None, and not
    one value of the lockstep changed (the long way books it)."""
    _, lock, rng = _twin_locksteps("LunarLander-v3", 4)
    before = {name: np.array(getattr(lock, name), copy=True) for name in _STATE}
    ids = np.arange(4, dtype=np.int32)
    o = rng.normal(size=(4, 8)).astype(np.float32)
    r = np.zeros(4, dtype=np.float32)
    no = np.zeros(4, dtype=bool)
    bad_o = o.copy()
    bad_o[2, 3] = np.inf
    bad_r = r.copy()
    bad_r[1] = np.nan
    assert lock.fast_step(ids, ids, bad_o, r, no, no) is None
    assert lock.fast_step(ids, ids, o, bad_r, no, no) is None
    assert lock.fast_step(ids[::-1].copy(), ids, o, r, no, no) is None
    for name in _STATE:
        assert same_bytes(getattr(lock, name), before[name]), name
    assert lock.t == 0 and lock.control._steps.value == 0


@needs_kernel
def test_fast_step_aborts_like_control_tick() -> None:
    """The tick inside the kernel: a stop raises Aborted("signal") before counting, a step budget
    raises Aborted("budget") once the count passes it, as `Control.tick` does."""
    _, lock, rng = _twin_locksteps("LunarLander-v3", 4)
    ids = np.arange(4, dtype=np.int32)
    o = rng.normal(size=(4, 8)).astype(np.float32)
    r, no = np.zeros(4, dtype=np.float32), np.zeros(4, dtype=bool)
    lock.control.stop()
    with pytest.raises(lockstep.Aborted, match="signal"):
        lock.fast_step(ids, ids, o, r, no, no)
    assert lock.control._steps.value == 0
    lock.control.clear()
    lock.control.begin(limit=6)
    assert lock.fast_step(ids, ids, o, r, no, no) is not None and lock.control._steps.value == 4
    with pytest.raises(lockstep.Aborted, match="budget"):
        lock.fast_step(ids, ids, o, r, no, no)
    assert lock.control._steps.value == 8
