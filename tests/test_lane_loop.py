"""The envpool runner's lanes (two groups of rows in flight, each its own lockstep) give the same
results in the compiled loop (`_step.Population.run`), in the Python loop with the compiled step,
and in the Python loop with the numpy reference, on fake pools.

The pools here are fakes with envpool's flat calls (`_send`, `_recv`, its state and action
keys): their episodes are a deterministic function of each env's seed and actions, they can
put a NaN into a chosen observation or answer a step in another order, and they fail a test
that receives a step nobody sent (a real pool would hang). So every way a step is booked (rows
ending, the step limit, non-finite values, reordered answers, a stop, a step budget) is
compared between the compiled loop, the Python loop and numpy, with no envpool installed.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from tree_es.compiled import TreeLayout
from tree_es.runners import envpool as backend
from tree_es.runners import episodes, lockstep
from tree_es.runners.base import Runner
from tree_es.tree import Tree

needs_kernel = pytest.mark.skipif(lockstep.kernel is None, reason="the C step kernel is not built")


class FakePool:
    """envpool's flat calls over envs whose episode is a function of their seed and actions:
    an episode of env k ends (done) after 3 + seed % 23 steps, or is truncated at step 20."""

    _action_keys = ["env_id", "players.env_id", "action"]
    _state_keys = ["obs", "reward", "done", "info:env_id", "trunc", "elapsed_step"]

    def __init__(self, seeds: np.ndarray, d: int, discrete: bool, nan: set, reorder: set) -> None:
        self.seeds = np.asarray(seeds, dtype=np.int64)
        self.d, self.discrete = d, discrete
        self.nan, self.reorder = nan, reorder  # (seed, step) with a NaN observation; pool steps answered reversed
        self.spec = SimpleNamespace(config=SimpleNamespace(max_num_players=1))
        self._spec = SimpleNamespace(_action_spec=[(np.int32,), (np.int32,), (np.int32 if discrete else np.float32,)])
        k = np.arange(self.seeds.size)[:, None] + np.arange(d)[None, :]
        self.x = np.sin(self.seeds[:, None] * 0.37 + k)  # each env's state
        self.t = np.zeros(self.seeds.size, dtype=np.int64)
        self.sent: tuple[np.ndarray, Any] | None = None
        self.steps = 0

    def reset(self) -> tuple[np.ndarray, dict]:
        return self.x.astype(np.float32), {"env_id": np.arange(self.seeds.size, dtype=np.int32)}

    def _send(self, message: list) -> None:
        assert self.sent is None, "sent twice without receiving"
        ids, players, acts = message
        assert ids.dtype == np.int32 and np.array_equal(ids, players)
        assert acts.dtype == self._spec._action_spec[-1][0] and acts.shape[0] == ids.size
        self.sent = (ids.copy(), acts)  # the actions are read when the step runs, as envpool's threads do

    def _recv(self) -> list:
        assert self.sent is not None, "received a step nobody sent"
        ids, acts = self.sent
        self.sent = None
        self.steps += 1
        a = np.asarray(acts, dtype=np.float64).reshape(ids.size, -1)
        x = self.x[ids] * 0.9 + 0.05 * (a.mean(axis=1, keepdims=True) - 0.5) + 0.01 * np.cos(self.t[ids, None])
        self.x[ids] = x
        self.t[ids] += 1
        t, s = self.t[ids], self.seeds[ids]
        obs = x.astype(np.float32)
        for i, (seed, step) in enumerate(zip(s.tolist(), t.tolist())):
            if (seed, step) in self.nan:
                obs[i, 0] = np.nan
        reward = (np.cos(x.sum(axis=1)) - 0.1 * np.abs(a).sum(axis=1)).astype(np.float32)
        done = t >= 3 + s % 23
        trunc = ~done & (t >= 20)
        order = np.arange(ids.size)[::-1] if self.steps in self.reorder else np.arange(ids.size)
        out = {"obs": obs, "reward": reward, "done": done, "info:env_id": ids, "trunc": trunc, "elapsed_step": t}
        return [np.ascontiguousarray(out[key][order]) for key in self._state_keys]


class FakeRunner(backend.EnvpoolRunner):
    """The envpool runner on `FakePool`s (LunarLander's spaces if discrete, else BipedalWalker's)."""

    def __init__(self, discrete: bool, nsteps: int = 0, nan: set | None = None, reorder: set | None = None) -> None:
        Runner.__init__(self, "LunarLander-v3" if discrete else "BipedalWalker-v3", {}, nsteps)
        d = 8 if discrete else 24
        self.obs_space = gym.spaces.Box(-np.inf, np.inf, (d,), np.float32)
        self.act_space = gym.spaces.Discrete(4) if discrete else gym.spaces.Box(-1.0, 1.0, (4,), np.float32)
        self.d, self.discrete, self.nan, self.reorder = d, discrete, nan or set(), reorder or set()
        self.num_threads = 0
        self.pools: list[FakePool] = []

    def make_pool(self, seeds: np.ndarray) -> FakePool:
        pool = FakePool(seeds, self.d, self.discrete, self.nan, self.reorder)
        self.pools.append(pool)
        return pool


def _population(discrete: bool, leaf: str, P: int = 7, E: int = 3) -> tuple[TreeLayout, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(5)
    tree = Tree.complete(2, 8 if discrete else 24, 4, leaf, rng, 0.1)
    tree.add_node(rng)
    W = tree.get_weights()[None, :] + 0.5 * rng.standard_normal((P, tree.n_weights))
    seeds = np.arange(P * E, dtype=np.int64) * 7 + 1
    return TreeLayout.of(tree), np.repeat(W, 1, axis=0)[np.arange(P * E) // E], seeds


def _run(runner: FakeRunner, leaf: str = "linear", P: int = 7, E: int = 3) -> episodes.Episodes:
    layout, W, seeds = _population(runner.discrete, leaf, P, E)
    return runner.run(layout, W, seeds, count=True, collect=True)


def _same(a: episodes.Episodes, b: episodes.Episodes) -> None:
    for field in ("returns", "lengths", "nonfinite", "counts", "obs_sum", "obs_sq"):
        x, y = np.asarray(getattr(a, field)), np.asarray(getattr(b, field))
        assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes(), field


CASES = [
    pytest.param(True, 0, set(), set(), id="discrete"),
    pytest.param(False, 0, set(), set(), id="continuous"),
    pytest.param(True, 9, set(), set(), id="step-limit"),
    pytest.param(False, 0, {(8, 2), (36, 5), (1, 1)}, set(), id="nan-observations"),
    pytest.param(True, 0, set(), {3, 4, 11}, id="reordered-answers"),
    pytest.param(False, 6, {(15, 3)}, {2}, id="all-at-once"),
]


#: (kernel built, compiled loop): the compiled loop, the Python loop with the compiled step, numpy
WAYS = ((True, True), (True, False), (False, False))


def _both(monkeypatch: pytest.MonkeyPatch, make: Any, **kw: Any) -> list[episodes.Episodes]:
    """The evaluation `_run(make(), **kw)` in each of the `WAYS` (all equal), each leaving no
    step in flight."""
    runs = []
    for built, loop in WAYS:
        with monkeypatch.context() as m:
            if not built:
                m.setattr(lockstep, "kernel", None)
            m.setattr(backend, "COMPILED_LOOP", loop)
            runner = make()
            runs.append(_run(runner, **kw))
            assert runner.pools and all(p.sent is None for p in runner.pools)
    for run in runs[1:]:
        _same(runs[0], run)
    return runs


@needs_kernel
@pytest.mark.parametrize(("discrete", "nsteps", "nan", "reorder"), CASES)
@pytest.mark.parametrize("leaf", ["constant", "linear", "perceptron"])
def test_the_compiled_loop_and_step_equal_numpy(
    discrete: bool, nsteps: int, nan: set, reorder: set, leaf: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Every field of a whole evaluation (returns, lengths, non-finite flags, visits, observation
    sums) in every way a step is booked, for every leaf type (perceptron leaves are stepped in
    the Python loop: their sigmoid is numpy's)."""
    runs = _both(monkeypatch, lambda: FakeRunner(discrete, nsteps, nan, reorder), leaf=leaf)
    if nan:
        assert runs[0].nonfinite.any()
    if nsteps:
        assert runs[0].lengths.max() == nsteps


@needs_kernel
@pytest.mark.parametrize("loop", [True, False])
def test_the_compiled_step_books_every_step_of_a_tree(loop: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    """With the kernel built, no step of a tree is booked or acted on in numpy, in both lanes
    (the rows are split into two pools), a reordered answer, NaNs and the step limit included;
    in the compiled loop only the reordered answer is booked in Python (`_Lane.finish`)."""

    def refuse(*args: Any) -> None:
        raise AssertionError("numpy path taken")

    finished: list[int] = []
    finish = backend._Lane.finish
    monkeypatch.setattr(backend, "COMPILED_LOOP", loop)
    monkeypatch.setattr(backend._Lane, "finish", lambda lane, answer: finished.append(1) or finish(lane, answer))
    monkeypatch.setattr(lockstep.Lockstep, "_book_numpy", refuse)
    monkeypatch.setattr(lockstep.Lockstep, "_actions_numpy", refuse)
    runner = FakeRunner(False, 9, {(8, 2)}, {2})
    ep = _run(runner)
    assert len(runner.pools) == backend.LANES and (ep.lengths > 0).all() and ep.nonfinite.any()
    steps = sum(pool.steps for pool in runner.pools)
    assert len(finished) == (backend.LANES if loop else steps)  # step 2 of each pool is answered reversed


@needs_kernel
def test_the_compiled_loop_raises_where_python_would(monkeypatch: pytest.MonkeyPatch) -> None:
    """An error inside the compiled loop (here the pool's receive) is raised once every lane
    knows where it stands: no lane waits for a step it has received."""
    runner = FakeRunner(True)
    layout, W, seeds = _population(True, "linear")
    make = runner.make_pool

    def failing(seeds: np.ndarray) -> FakePool:
        pool = make(seeds)
        recv = pool._recv

        def broken() -> list:
            if pool.steps == 4:
                pool.sent = None
                raise OSError("pool gone")
            return recv()

        pool._recv = broken  # type: ignore[method-assign]
        return pool

    monkeypatch.setattr(runner, "make_pool", failing)
    with pytest.raises(OSError, match="pool gone"):
        runner.run(layout, W, seeds, count=True)
    assert all(p.sent is None for p in runner.pools)


@needs_kernel
@pytest.mark.parametrize("P", [1, 2])
def test_one_lane_and_one_row(P: int, monkeypatch: pytest.MonkeyPatch) -> None:
    """Fewer rows than two lanes need (`LANE_MIN_ROWS` each): one pool, and one row alone."""
    runners: list[FakeRunner] = []

    def make() -> FakeRunner:
        runners.append(FakeRunner(False, 0, {(8, 2)}))
        return runners[-1]

    _both(monkeypatch, make, P=P, E=3 if P == 2 else 1)
    assert all(len(r.pools) == 1 for r in runners)


@pytest.mark.parametrize("why", ["signal", "budget"])
def test_an_abort_leaves_no_step_in_flight(why: str) -> None:
    """A stop or a passed step budget raises Aborted with that reason; every pool's step in
    flight is collected, and the next evaluation is the same as a fresh one."""
    runner = FakeRunner(True)
    runner.control = episodes.Control()
    if why == "signal":
        runner.control.stop()
    else:
        runner.control.begin(limit=40)
    with pytest.raises(episodes.Aborted, match=why):
        _run(runner)
    assert all(p.sent is None for p in runner.pools)
    runner.control.clear()
    runner.control.begin()
    again = _run(runner)
    _same(again, _run(FakeRunner(True)))


@pytest.mark.parametrize("compiled", [True, False])
def test_a_lanes_rows_stay_in_its_own_arrays_either_way(compiled: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    """A lane's pool ids and observations are leading rows of the arrays it was made with, moved
    in place as rows end, in the compiled loop and in the Python loop alike."""
    if compiled and lockstep.kernel is None:
        pytest.skip("the C step kernel is not built")
    monkeypatch.setattr(backend, "COMPILED_LOOP", compiled)
    runner = FakeRunner(True, 0, {(8, 2)})
    layout, W, seeds = _population(True, "linear", 3, 2)
    loop = lockstep.Lockstep(layout, W, runner.adapter("linear"), np.int32, True, arrays=True)
    lane = backend._Lane(runner, loop, np.arange(6), seeds)
    ids, obs = lane.ids, lane.obs

    def in_place() -> bool:
        return all(a is own or a.base is own for a, own in ((lane.ids, ids), (lane.obs, obs)))

    lane.send()
    lanes = [lane]
    if compiled:
        assert lane.compiled()
        backend._run_compiled(lanes)
    else:
        while lane.step():
            assert in_place()
    assert in_place() and lane.ids.size == 0 and not lane.pending
    assert (loop.results.lengths > 0).all() and loop.results.nonfinite.sum() == 1
