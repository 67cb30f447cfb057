"""The lockstep episode machinery every simulator runner shares (thesis 2.1, Algorithm 1).

Every (individual, episode) pair of an evaluation is a *row* with its own environment, and
all live rows step in lockstep: one batched model call per step gives the actions of every
live row (`compiled.BatchedTree`), then the runner steps each row's env. `Lockstep` holds
the bookkeeping (returns, lengths, non-finite values, node visits, observation sums for
`normalize.RunningStats`), `RowSource` hands rows to the processes of an evaluation, and
`Control` carries what the processes share while they run: a stop flag set by SIGTERM or
SIGINT, and the steps taken so far against a step budget, so that neither a signal nor
the budget has to wait for a generation to end.
"""

from __future__ import annotations

import copy
import math
import multiprocessing
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..compiled import ACT_DTYPES, ARGMAX, CLIP, RAW, TreeLayout, kernel
from ..models import batched
from ..policy import Adapter

_add_reduce = np.add.reduce  # ndarray.sum without its Python wrapper


class EnvError(RuntimeError):
    """The environment raised while stepping; the message names env, seed and step."""


class Aborted(RuntimeError):
    """An evaluation stopped before its end: `reason` is "signal" or "budget"."""

    def __init__(self, reason: str) -> None:
        super().__init__(f"evaluation aborted ({reason})")
        self.reason = reason


class Control:
    """Flags shared by the processes of one evaluator (lock-free shared memory).

    `stop()` asks every process to abort its evaluation at the next step (a signal handler
    may call it). `steps` counts the env steps of the current evaluation across processes
    and `limit` (0 = none) aborts it once they pass the budget. Updates from two processes
    may race, so the count can only be too low: an abort it triggers is always real, and
    the search decides on exact counts afterwards.
    """

    def __init__(self, ctx: Any = None) -> None:
        mp = ctx or multiprocessing
        self._stop = mp.RawValue("b", 0)
        self._steps = mp.RawValue("q", 0)
        self._limit = mp.RawValue("q", 0)

    def stop(self) -> None:
        """Abort every running evaluation at its next step."""
        self._stop.value = 1

    @property
    def stopped(self) -> bool:
        """Whether `stop` was called (and not cleared)."""
        return bool(self._stop.value)

    def begin(self, limit: int = 0) -> None:
        """Start an evaluation with a step limit (0 = none); a pending stop stays pending."""
        self._steps.value = 0
        self._limit.value = max(0, int(limit))

    def clear(self) -> None:
        """Forget a stop (after it was handled)."""
        self._stop.value = 0

    def tick(self, n: int) -> None:
        """Count `n` env steps; raise `Aborted` if stopped or over the limit."""
        if self._stop.value:
            raise Aborted("signal")
        steps = self._steps.value + n
        self._steps.value = steps
        limit = self._limit.value
        if limit and steps > limit:
            raise Aborted("budget")


@dataclass
class Episodes:
    """Per-episode results, rows = (individual, episode) or reshaped to (P, E)."""

    returns: np.ndarray
    lengths: np.ndarray
    nonfinite: np.ndarray  # bool: a reward or observation was NaN or infinite
    counts: np.ndarray | None = None  # node activation counts per row (trees only)
    obs_sum: np.ndarray | None = None  # (rows, obs dim) sums of the observations acted on
    obs_sq: np.ndarray | None = None  # (rows, obs dim) sums of their squares
    distance: np.ndarray | None = None  # forward distance walked per row (`Shaping`), obs units
    fell: np.ndarray | None = None  # bool per row: the episode ended in a fall (`Shaping`)

    def reshape(self, P: int, E: int) -> Episodes:
        """View as (P, E); counts are summed over each individual's episodes (observation
        sums stay per row)."""
        counts = None if self.counts is None else self.counts.reshape(P, E, -1).sum(1)
        return Episodes(
            self.returns.reshape(P, E),
            self.lengths.reshape(P, E),
            self.nonfinite.reshape(P, E),
            counts,
            self.obs_sum,
            self.obs_sq,
            None if self.distance is None else self.distance.reshape(P, E),
            None if self.fell is None else self.fell.reshape(P, E),
        )

    def obs_moments(self) -> tuple[float, np.ndarray, np.ndarray] | None:
        """(count, sum, sum of squares) of the observations of every finite row, added in row
        order (so independent of how rows were spread over workers); None if not collected."""
        if self.obs_sum is None or self.obs_sq is None:
            return None
        ok = ~self.nonfinite.reshape(-1)
        count = float(self.lengths.reshape(-1)[ok].sum())
        return count, self.obs_sum[ok].sum(axis=0), self.obs_sq[ok].sum(axis=0)


@dataclass(frozen=True)
class Shaping:
    """How a lockstep run watches, and for training may change, a walker's episodes.

    `velocity` is the observation index of the hull's horizontal velocity: its sum over an
    episode's steps is the distance walked (recorded per row in `Episodes.distance`), and a
    step whose reward is `fall_reward` ends the episode in a fall (`Episodes.fell`). For
    training only: a fall's reward becomes `fall_penalty` (nan: unchanged), and an episode
    ends once its distance has not passed its furthest point by `margin` for
    `progress_steps` steps (0: never). A lockstep with a shaping steps in Python.
    """

    velocity: int
    fall_reward: float
    fall_penalty: float = math.nan
    progress_steps: int = 0
    margin: float = 0.5


class RowSource:
    """Hands out the row indices 0..n-1 of one evaluation, each once, a few at a time.

    In one process it is a plain counter; `Evaluator` gives its processes one shared
    counter, so each process takes rows as its own episodes end. `target` is how many rows
    a process keeps live while rows are left. `episodes` = E > 1 hands the rows out
    episode-major (every individual's first episode, then every second one, ...; row
    k = individual k // E on seed k % E): an individual's episodes tend to be alike in
    length (a walker that stands runs to the step limit on every seed), and handed out
    together they pile onto one process (`RowSource.order`, docs/speed.md). Which process
    runs a row never changes its result, so neither does the order.
    """

    def __init__(self, n: int, target: int | None = None, counter: Any = None, episodes: int = 1) -> None:
        self.n = n
        self.target = n if target is None else max(1, target)
        self.counter = counter  # a multiprocessing.Value shared by the processes, or None
        self._next = 0
        self._order = self.order(n, episodes)

    @staticmethod
    def order(n: int, episodes: int) -> np.ndarray | None:
        """The rows in handout order for `episodes` per individual (None: 0..n-1)."""
        if episodes <= 1 or n % episodes:
            return None
        return np.arange(n, dtype=np.intp).reshape(-1, episodes).T.reshape(-1)

    def take(self, m: int) -> np.ndarray:
        """Up to `m` rows nobody has taken yet (none when all are taken)."""
        if m <= 0:
            return np.zeros(0, dtype=np.intp)
        if self.counter is None:
            start = self._next
            self._next = stop = min(self.n, start + m)
        else:
            with self.counter.get_lock():
                start = self.counter.value
                stop = min(self.n, start + m)
                self.counter.value = stop
        if self._order is None:
            return np.arange(start, stop)
        return self._order[start:stop]


class Lockstep:
    """The bookkeeping of a lockstep run over rows, shared by the runners of every backend.

    The live rows are kept compact, in live order: when rows end (or join), the policy is
    rebuilt for the live rows only, so its cost per step follows the live rows, not the
    population. One step of a runner: `actions(obs)` for the live rows, step each live
    row's env, then `end_step(...)`, which says which live rows go on.
    """

    def __init__(
        self,
        layout: Any,
        weights: np.ndarray,
        adapter: Adapter,
        act_dtype: Any,
        count: bool,
        nsteps: int = 0,
        arrays: bool = False,
        collect: bool = False,
        control: Control | None = None,
        shaping: Shaping | None = None,
    ) -> None:
        K = weights.shape[0]
        self.shaping = shaping
        self.distance = np.zeros(K) if shaping is not None else None
        self.fell = np.zeros(K, dtype=bool) if shaping is not None else None
        self._dist = np.zeros(0)  # the live rows' distance walked, furthest point, steps since
        self._far = np.zeros(0)
        self._since = np.zeros(0, dtype=np.int64)
        self.control = control
        self.layout, self.weights = layout, weights
        self.limit = nsteps if nsteps > 0 else 0
        self.returns = np.zeros(K)
        self.lengths = np.zeros(K, dtype=np.int64)
        self.bad = np.zeros(K, dtype=bool)
        self._taken: list[np.ndarray] = []
        self.t = 0  # lockstep steps so far
        self.live = np.zeros(0, dtype=np.intp)
        self.ret = np.zeros(0)  # running returns of the live rows
        self.start = np.zeros(0, dtype=np.int64)  # the step at which each live row joined
        n_nodes = getattr(layout, "n_nodes", 0)
        self.counts = np.zeros((K, n_nodes), dtype=np.int64) if count and n_nodes else None
        self._live_counts = None if self.counts is None else np.zeros((0, n_nodes), dtype=np.int64)
        d = adapter.n_inputs
        self.obs_sum = np.zeros((K, d)) if collect else None
        self.obs_sq = np.zeros((K, d)) if collect else None
        self._live_sum = np.zeros((0, d))
        self._live_sq = np.zeros((0, d))
        self.policy: Any = None
        self.inputs = _input_map(adapter)
        self.to_actions = _action_map(adapter, act_dtype, arrays)
        # trees act through `BatchedTree.act` (one call of the C kernel where built), which
        # also maps the outputs to actions where that map is an argmax or a float32 clip
        self.tree = isinstance(layout, TreeLayout)
        self.mode, self.low, self.high = _kernel_map(adapter, act_dtype, arrays) if self.tree else (RAW, None, None)
        self.listed = self.mode == ARGMAX and not arrays  # gymnasium's discrete envs take Python ints
        # `fast_step`: the kernel maps the outputs and the observations are the inputs
        leaf = getattr(layout, "leaf", "")
        self.fast = (
            kernel is not None
            and self.mode != RAW
            and leaf != "perceptron"
            and self.inputs is _identity
            and shaping is None
        )
        self._fast: tuple | None = None  # `_fast_args`, until rows end or join
        self._results = (self.returns, self.lengths, self.counts, self.obs_sum, self.obs_sq)
        self._ctl = None if control is None else (control._stop, control._steps, control._limit)

    def join(self, rows: np.ndarray) -> None:
        """Rows that start an episode now; they go after the live rows."""
        self._taken.append(rows)
        self.live = np.concatenate([self.live, rows])
        self.ret = np.concatenate([self.ret, np.zeros(rows.size)])
        self.start = np.concatenate([self.start, np.full(rows.size, self.t, dtype=np.int64)])
        if self.shaping is not None:
            self._dist = np.concatenate([self._dist, np.zeros(rows.size)])
            self._far = np.concatenate([self._far, np.zeros(rows.size)])
            self._since = np.concatenate([self._since, np.zeros(rows.size, dtype=np.int64)])
        if self._live_counts is not None:
            assert self.counts is not None  # both exist when visits are counted
            self._live_counts = np.concatenate(
                [self._live_counts, np.zeros((rows.size, self.counts.shape[1]), dtype=np.int64)]
            )
        if self.obs_sum is not None:
            assert self._live_sum is not None and self._live_sq is not None  # both exist when observations are summed
            fresh = np.zeros((rows.size, self._live_sum.shape[1]))
            self._live_sum = np.concatenate([self._live_sum, fresh])
            self._live_sq = np.concatenate([self._live_sq, fresh])
        self.policy = None
        self._fast = None

    def twin(self) -> Lockstep:
        """A second lockstep writing into the same results, with its own live rows, step count
        and policy: a runner with two groups of rows in flight books each group in its own."""
        new = copy.copy(self)
        new.t = 0
        new.live, new.ret, new.start = self.live[:0], self.ret[:0], self.start[:0]
        new._dist, new._far, new._since = self._dist[:0], self._far[:0], self._since[:0]
        if self._live_counts is not None:
            new._live_counts = self._live_counts[:0]
        new._live_sum, new._live_sq = self._live_sum[:0], self._live_sq[:0]
        new.policy = None
        new._fast = None
        return new

    @property
    def steps(self) -> np.ndarray:
        """Steps taken so far by each live row."""
        return self.t - self.start

    def actions(self, obs: np.ndarray) -> Any:
        """Actions of the live rows for their raw observations (a list or an array, row-indexable)."""
        if self.policy is None:
            self.policy = batched(self.layout, self.weights[self.live])
        if self.obs_sum is not None:
            if kernel is None:
                self._live_sum += obs
                self._live_sq += obs * obs
            else:
                kernel.add_moments(obs.size, self._live_sum, self._live_sq, obs)
        if not self.tree:
            return self.to_actions(self.policy.forward(self.inputs(obs), self._live_counts))
        out = self.policy.act(self.inputs(obs), self._live_counts, self.mode, self.low, self.high)
        if self.mode == RAW:
            return self.to_actions(out)
        return out.tolist() if self.listed else out

    def fast_step(
        self,
        got: np.ndarray,
        ids: np.ndarray,
        obs: np.ndarray,
        rewards: np.ndarray,
        done: np.ndarray,
        trunc: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, int] | None:
        """`end_step` and the next `actions` in one call of the kernel (`_step.step`), for a pool's
        step: the pool answered for `ids` in order (`got`), nothing is non-finite and the step
        limit is not reached. The rows that ended are booked and the live arrays, `ids`
        included, keep the others in place. Returns the float64 observations and the actions of
        the m rows that go on, and m; or None (nothing booked: take the long way). Same
        arithmetic, same results as the long way (tests/test_step_kernel.py)."""
        args = self._fast if self._fast is not None else self._fast_args()
        if args is None:
            return None
        tree, moments, shape, dtype = args
        n = self.live.size
        obs64, acts = np.empty(obs.shape), np.empty(shape, dtype)
        assert kernel is not None  # _fast_args checked it
        m = kernel.step(
            n, obs.shape[-1], got, ids, done, trunc, obs, rewards, obs64, self.ret, self.live, self.start, self.t + 1,
            self.limit, self._results, moments, (*tree, acts), self._ctl,
        )  # fmt: skip
        if m < 0:
            if m == -1:
                return None
            raise Aborted("signal" if m == -2 else "budget")
        self.t += 1
        if m < n:  # rows ended: the kernel moved the others to the front of every live array
            self._trim(m)
            obs64, acts = obs64[:m], acts[:m]
        return obs64, acts, m

    def _trim(self, m: int) -> None:
        """Keep the first m live rows of every live array (after `_step.step` moved them there)."""
        self.live, self.ret, self.start = self.live[:m], self.ret[:m], self.start[:m]
        if self._live_counts is not None:
            self._live_counts = self._live_counts[:m]
        self._live_sum, self._live_sq = self._live_sum[:m], self._live_sq[:m]
        self.policy = self.policy.trim(m) if m else None
        self._fast = None

    def _fast_args(self) -> tuple | None:
        """The arguments of `fast_step`'s kernel call that hold until rows end or join (cached)."""
        p = self.policy
        if not self.fast or p is None:
            return None
        tree = (*p._tree, self._live_counts, p._out, self.mode, self.low, self.high)
        moments = (self._live_sum, self._live_sq) if self.obs_sum is not None else None
        shape = (p.P, p.layout.n_outputs) if self.mode == CLIP else p.P
        self._fast = (tree, moments, shape, ACT_DTYPES[self.mode])
        return self._fast

    def end_step(self, obs: np.ndarray, rewards: np.ndarray, ended: Any) -> np.ndarray | None:
        """Add the step's rewards; end the live rows that are done (positions `ended`), hit the
        step limit, or got a non-finite observation or return. None if every row goes on,
        else the boolean mask of the live rows that do."""
        self.t += 1
        if self.control is not None:
            self.control.tick(self.live.size)
        ret = self.ret
        if self.shaping is not None:
            rewards, ended = self._shape(obs, rewards, ended)
        if not _book(ret, rewards, obs):
            broken = ~(np.isfinite(obs).all(axis=1) & np.isfinite(ret))
            self.bad[self.live[broken]] = True
            ended = np.union1d(np.asarray(ended, dtype=np.intp), np.flatnonzero(broken))
        if self.limit and self.t - self.start[0] >= self.limit:  # rows join at the end: start[0] is the least
            ended = np.union1d(np.asarray(ended, dtype=np.intp), np.flatnonzero(self.steps >= self.limit))
        if len(ended) == 0:
            return None
        gone = np.asarray(ended, dtype=np.intp)
        keep = np.ones(self.live.size, dtype=bool)
        keep[gone] = False
        done = self.live[gone]
        self.returns[done] = ret[gone]
        self.lengths[done] = self.t - self.start[gone]
        live: list[np.ndarray] = [self.live, ret, self.start]
        if self.shaping is not None:
            assert self.distance is not None
            self.distance[done] = self._dist[gone]
            live += [self._dist, self._far, self._since]
        if self.counts is not None:
            assert self._live_counts is not None
            self.counts[done] = self._live_counts[gone]
            live.append(self._live_counts)
        if self.obs_sum is not None:
            assert self.obs_sq is not None and self._live_sum is not None and self._live_sq is not None
            self.obs_sum[done] = self._live_sum[gone]
            self.obs_sq[done] = self._live_sq[gone]
            live += [self._live_sum, self._live_sq]
        kept = keep_rows(keep, tuple(live))
        self.live, self.ret, self.start = kept[:3]
        if self.shaping is not None:
            self._dist, self._far, self._since = kept[3:6]
        if self.counts is not None:
            self._live_counts = kept[6 if self.shaping is not None else 3]
        if self.obs_sum is not None:
            self._live_sum, self._live_sq = kept[-2:]
        # a compiled tree keeps its gathered weights; other models are rebuilt for the live rows
        self.policy = self.policy.keep(keep) if hasattr(self.policy, "keep") and self.live.size else None
        self._fast = None
        return keep

    def _shape(self, obs: np.ndarray, rewards: Any, ended: Any) -> tuple[np.ndarray, Any]:
        """The step's rewards and ended rows under `shaping`: falls recorded (and re-priced),
        distances added, rows that stopped making progress ended."""
        sh = self.shaping
        assert sh is not None and self.fell is not None
        rewards = np.array(rewards, dtype=np.float64)
        pos = np.asarray(ended, dtype=np.intp)
        fall = pos[rewards[pos] == sh.fall_reward]
        self.fell[self.live[fall]] = True
        if not math.isnan(sh.fall_penalty):
            rewards[fall] = sh.fall_penalty
        self._dist += obs[:, sh.velocity]
        moved = self._dist > self._far + sh.margin
        self._far = np.where(moved, self._dist, self._far)
        self._since = np.where(moved, 0, self._since + 1)
        if sh.progress_steps:
            stuck = np.flatnonzero(self._since >= sh.progress_steps)
            if stuck.size:
                ended = np.union1d(pos, stuck)
        return rewards, ended

    def taken(self) -> np.ndarray:
        """Every row this run started, in order."""
        return np.concatenate(self._taken) if self._taken else np.zeros(0, dtype=np.intp)

    def episodes(self) -> Episodes:
        """The results of every row (zeros for rows not run here)."""
        return Episodes(
            self.returns, self.lengths, self.bad, self.counts, self.obs_sum, self.obs_sq, self.distance, self.fell
        )


def _identity(obs: np.ndarray) -> np.ndarray:
    """The inputs of unscaled observations: the observations."""
    return obs


def _input_map(adapter: Adapter) -> Callable[[np.ndarray], np.ndarray]:
    """`adapter.inputs` for float64 observation rows, with as few numpy calls as possible.

    Unscaled dimensions have mid 0 and half-width 1, and x - 0.0 and x / 1.0 are exact
    (signed zeros, infinities and NaNs included), so one subtraction and one division over
    all dimensions equal `adapter.inputs` bit for bit; with nothing scaled, the observations
    are the inputs.
    """
    unscaled = ~adapter.obs_scaled
    if not (np.all(adapter.obs_mid[unscaled] == 0.0) and np.all(adapter.obs_half[unscaled] == 1.0)):
        return adapter.inputs
    if not adapter.obs_scaled.any():
        return _identity
    mid, half = adapter.obs_mid, adapter.obs_half

    def inputs(obs: np.ndarray) -> np.ndarray:
        x = obs - mid
        x /= half
        return x

    return inputs


def keep_rows(keep: np.ndarray, arrays: tuple[np.ndarray, ...]) -> list[np.ndarray]:
    """The rows where the boolean mask `keep` is true of each array (rows = first axis): with
    the kernel, moved to the front of each array in place and returned as leading views (the
    arrays must be the caller's own), else `array[keep]`."""
    if kernel is not None:
        m = kernel.compact(keep.size, keep, arrays)
        return [a[:m] for a in arrays]
    return [a[keep] for a in arrays]


def _book(ret: np.ndarray, rewards: Any, obs: np.ndarray) -> bool:
    """`ret += rewards`, then True if every return and observation is finite. The kernel tests
    each value; numpy tests two sums (a sum is finite only if every term is), so an overflow
    can give False with every value finite: `end_step`'s exact test then finds nothing."""
    if kernel is not None:
        try:  # float64 observations and float32 or float64 rewards, C-contiguous
            return kernel.book(ret.size, obs.size, ret, rewards, obs)
        except (TypeError, ValueError, BufferError):  # other arrays: numpy
            pass
    ret += rewards
    return math.isfinite(_add_reduce(obs, None)) and math.isfinite(_add_reduce(ret, None))


def _kernel_map(adapter: Adapter, act_dtype: Any, arrays: bool) -> tuple[int, np.ndarray | None, np.ndarray | None]:
    """The `BatchedTree.act` mode that gives `_action_map`'s actions, with its bounds: ARGMAX for
    discrete actions (int32 arrays, or Python ints), CLIP for float32 Box actions that are
    clipped, else RAW (the outputs, mapped by `_action_map`)."""
    if adapter.discrete:
        return (ARGMAX, None, None) if not arrays or np.dtype(act_dtype) == np.int32 else (RAW, None, None)
    if not adapter.rescale and np.dtype(act_dtype) == np.float32:
        low = np.ascontiguousarray(adapter.act_low, dtype=np.float64)
        high = np.ascontiguousarray(adapter.act_high, dtype=np.float64)
        return CLIP, low, high
    return RAW, None, None


def _action_map(adapter: Adapter, act_dtype: Any, arrays: bool = False) -> Callable[[np.ndarray], Any]:
    """`adapter.actions` followed by the conversion env.step expects: Python ints (discrete; an
    `act_dtype` array if `arrays`) or `act_dtype` rows."""
    if adapter.discrete:
        if arrays:
            return lambda out: out.argmax(axis=-1).astype(act_dtype)
        return lambda out: out.argmax(axis=-1).tolist()
    low, high = adapter.act_low, adapter.act_high
    assert low is not None and high is not None  # a Box action space has bounds
    if adapter.rescale:
        span = high - low
        return lambda out: (low + out * span).astype(act_dtype)

    def clip(out: np.ndarray) -> np.ndarray:
        a = np.maximum(out, low)  # = np.clip(out, low, high), NaN included, minus its wrapper
        return np.minimum(a, high, out=a).astype(act_dtype)

    return clip
