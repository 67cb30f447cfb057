"""The lockstep bookkeeping every simulator runner shares (thesis 2.1, Algorithm 1).

All live rows of a process step in lockstep: `actions(obs)` gives every live row's action in
one batched model call, the runner steps each row's env, and `end_step` books the step: the
rewards added, the rows that ended (done, truncated, a non-finite value, the step limit)
given their results (`episodes.Episodes`), the others moved to the front of every live array,
so the policy's cost per step follows the live rows.

One step, two implementations of the same arithmetic. numpy (`_actions_numpy`,
`_book_numpy`) is the reference, and what runs where the C kernel is not built and for
models it does not step (MLPs, walker shaping). For trees the compiled step
(`_step.Population`, src/tree_es/_step.c) does it in one call each, reading this object's
arrays by name (`live`, `ret`, `start`, `live_counts`, `live_sum`, `live_sq`, `low`, `high`,
`limit`, `results` and the `policy`'s) once per population. Both move the rows that go on to
the front of the same arrays in place (`keep_rows`), so what a caller holds after a step does
not depend on which ran; tests/test_step_kernel.py checks they agree bit for bit.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Sequence
from types import ModuleType
from typing import Any

import numpy as np

from ..compiled import TreeLayout
from ..functions import sigmoid
from ..models import batched
from ..policy import Adapter
from .episodes import Control, Episodes, Shaping

kernel: ModuleType | None  # the compiled step, built by `pip install -e .` where a C compiler is
try:
    from .. import _step as kernel
except ImportError:  # pragma: no cover - depends on the install
    kernel = None

_add_reduce = np.add.reduce  # ndarray.sum without its Python wrapper


class Lockstep:
    """The bookkeeping of a lockstep run over rows, shared by the runners of every backend.

    The live rows are kept compact, in live order (rows join at the end). One step of a
    runner: `actions(obs)` for the live rows, step each live row's env, then
    `end_step(...)`, which says which live rows go on.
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
        K, d = weights.shape[0], adapter.n_inputs
        n_nodes = getattr(layout, "n_nodes", 0)
        counted = count and n_nodes > 0
        self.layout, self.weights = layout, weights
        self.control, self.shaping = control, shaping
        self.limit = nsteps if nsteps > 0 else 0
        self.n_inputs = d
        self.results = Episodes(
            np.zeros(K),
            np.zeros(K, dtype=np.int64),
            np.zeros(K, dtype=bool),
            np.zeros((K, n_nodes), dtype=np.int64) if counted else None,
            np.zeros((K, d)) if collect else None,
            np.zeros((K, d)) if collect else None,
            np.zeros(K) if shaping is not None else None,
            np.zeros(K, dtype=bool) if shaping is not None else None,
        )
        self._taken: list[np.ndarray] = []
        self.t = 0  # lockstep steps so far
        # the live rows' arrays, in live order: result row, running return, the step each joined,
        # node visits, observation sums; under shaping the distance walked, its furthest point
        # and the steps since
        self.live = np.zeros(0, dtype=np.intp)
        self.ret = np.zeros(0)
        self.start = np.zeros(0, dtype=np.int64)
        self.live_counts = np.zeros((0, n_nodes), dtype=np.int64) if counted else None
        self.live_sum = np.zeros((0, d)) if collect else None
        self.live_sq = np.zeros((0, d)) if collect else None
        self._dist, self._far, self._since = np.zeros(0), np.zeros(0), np.zeros(0, dtype=np.int64)
        self.policy: Any = None  # the model of the live rows, built when they act
        self.population: Any = None  # the compiled step over the policy and the live arrays
        self.inputs = _input_map(adapter)
        self.to_actions = _action_map(adapter, act_dtype, arrays)
        self.listed = adapter.discrete and not arrays  # gymnasium's discrete envs take Python ints
        leaf = getattr(layout, "leaf", "")
        self.acts, self.low, self.high = _acts_dtype(adapter, act_dtype, arrays, leaf)
        self.perceptron = leaf == "perceptron"
        self.compiled = kernel is not None and isinstance(layout, TreeLayout) and shaping is None

    @property
    def n_live(self) -> int:
        """The live rows."""
        return self.live.size

    @property
    def steps(self) -> np.ndarray:
        """Steps taken so far by each live row."""
        return self.t - self.start

    def join(self, rows: np.ndarray) -> None:
        """Rows that start an episode now; they go after the live rows."""
        self._taken.append(rows)
        n = rows.size
        self.live = np.concatenate([self.live, rows])
        self.ret = np.concatenate([self.ret, np.zeros(n)])
        self.start = np.concatenate([self.start, np.full(n, self.t, dtype=np.int64)])
        if self.shaping is not None:
            self._dist = np.concatenate([self._dist, np.zeros(n)])
            self._far = np.concatenate([self._far, np.zeros(n)])
            self._since = np.concatenate([self._since, np.zeros(n, dtype=np.int64)])
        if self.live_counts is not None:
            self.live_counts = np.concatenate([self.live_counts, np.zeros((n, self.live_counts.shape[1]), np.int64)])
        if self.live_sum is not None and self.live_sq is not None:
            self.live_sum = np.concatenate([self.live_sum, np.zeros((n, self.n_inputs))])
            self.live_sq = np.concatenate([self.live_sq, np.zeros((n, self.n_inputs))])
        self.policy = self.population = None

    def twin(self) -> Lockstep:
        """A second lockstep writing into the same results, with its own live rows, step count
        and policy: a runner with two groups of rows in flight books each group in its own."""
        new = copy.copy(self)
        new.t = 0
        new._trim(0)
        return new

    def actions(self, obs: np.ndarray) -> Any:
        """Actions of the live rows for their raw float64 observations (a list or an array,
        row-indexable); their observations are added to the sums first."""
        if self.policy is None:
            self.policy = batched(self.layout, self.weights[self.live])
            self.population = kernel.Population(self) if self.compiled and kernel is not None else None
        if self.population is None:
            return self._actions_numpy(obs)
        n = self.live.size
        acts = np.empty(n if self.acts is np.int32 else (n, self.policy.n_outputs), self.acts)
        self.population.act(obs, self.inputs(obs), acts)
        if self.acts is np.float64:
            return self.to_actions(sigmoid(acts) if self.perceptron else acts)
        return acts.tolist() if self.listed else acts

    def _actions_numpy(self, obs: np.ndarray) -> Any:
        """`actions` in numpy: the reference."""
        if self.live_sum is not None and self.live_sq is not None:
            self.live_sum += obs
            self.live_sq += obs * obs
        return self.to_actions(self.policy.forward(self.inputs(obs), self.live_counts))

    def end_step(self, obs: np.ndarray, rewards: np.ndarray, ended: Sequence[int] | np.ndarray) -> np.ndarray | None:
        """Add the step's rewards; end the live rows that are done (`ended`: their positions or a
        boolean mask), hit the step limit, or got a non-finite observation or return. None if
        every row goes on, else the boolean mask of the live rows that do, which every live
        array now holds in its first rows (`keep_rows`)."""
        self.t += 1
        if self.control is not None:
            self.control.tick(self.live.size)
        if self.population is None:
            return self._book_numpy(obs, rewards, ended)
        n = self.live.size
        if not (isinstance(ended, np.ndarray) and ended.dtype == np.bool_):
            mask = np.zeros(n, dtype=bool)
            mask[np.asarray(ended, dtype=np.intp)] = True
            ended = mask
        keep = np.empty(n, dtype=bool)
        m = self.population.book(self.t, obs, rewards, ended, keep)
        if m == n:
            return None
        self._trim(m)
        return keep

    def stepped(self, t: int, n: int) -> None:
        """Where a compiled loop that booked this lockstep's steps left it (`_step.Population.run`):
        t steps, the first n live rows going on (moved there in place)."""
        self.t = t
        if n < self.live.size:
            self._trim(n)

    def _book_numpy(self, obs: np.ndarray, rewards: Any, ended: Any) -> np.ndarray | None:
        """`end_step` in numpy: the reference."""
        if isinstance(ended, np.ndarray) and ended.dtype == np.bool_:
            ended = np.flatnonzero(ended)
        if self.shaping is not None:
            rewards, ended = self._shape(obs, rewards, ended)
        ret = self.ret
        ret += rewards
        # a sum is finite only if every term is: two sums, then the exact test when one is not
        if not (math.isfinite(_add_reduce(obs, None)) and math.isfinite(_add_reduce(ret, None))):
            broken = ~(np.isfinite(obs).all(axis=1) & np.isfinite(ret))
            self.results.nonfinite[self.live[broken]] = True
            ended = np.union1d(np.asarray(ended, dtype=np.intp), np.flatnonzero(broken))
        if self.limit and self.t - self.start[0] >= self.limit:  # rows join at the end: start[0] is the least
            ended = np.union1d(np.asarray(ended, dtype=np.intp), np.flatnonzero(self.steps >= self.limit))
        if len(ended) == 0:
            return None
        gone = np.asarray(ended, dtype=np.intp)
        keep = np.ones(self.live.size, dtype=bool)
        keep[gone] = False
        done, res = self.live[gone], self.results
        res.returns[done] = ret[gone]
        res.lengths[done] = self.t - self.start[gone]
        for result, live in (
            (res.distance, self._dist),
            (res.counts, self.live_counts),
            (res.obs_sum, self.live_sum),
            (res.obs_sq, self.live_sq),
        ):
            if result is not None and live is not None:
                result[done] = live[gone]
        m = int(np.count_nonzero(keep))
        keep_rows(keep, self._live_arrays())
        self._trim(m)
        return keep

    def _live_arrays(self) -> tuple[np.ndarray, ...]:
        """Every array with a row per live row, the policy's included (if it keeps its rows)."""
        arrays: list[np.ndarray] = [self.live, self.ret, self.start]
        if self.shaping is not None:
            arrays += [self._dist, self._far, self._since]
        arrays += [a for a in (self.live_counts, self.live_sum, self.live_sq) if a is not None]
        return (*arrays, *getattr(self.policy, "row_arrays", ()))

    def _trim(self, m: int) -> None:
        """Keep the first m rows of every live array (after the rows that go on were moved there)."""
        self.live, self.ret, self.start = self.live[:m], self.ret[:m], self.start[:m]
        self._dist, self._far, self._since = self._dist[:m], self._far[:m], self._since[:m]
        if self.live_counts is not None:
            self.live_counts = self.live_counts[:m]
        if self.live_sum is not None and self.live_sq is not None:
            self.live_sum, self.live_sq = self.live_sum[:m], self.live_sq[:m]
        if m and hasattr(self.policy, "trim"):
            self.policy.trim(m)  # a compiled tree keeps its gathered weights (and its population)
        else:
            self.policy = self.population = None  # other models are rebuilt for the live rows

    def _shape(self, obs: np.ndarray, rewards: Any, ended: Any) -> tuple[np.ndarray, Any]:
        """The step's rewards and ended rows under `shaping`: falls recorded (and re-priced),
        distances added, rows that stopped making progress ended."""
        sh = self.shaping
        assert sh is not None and self.results.fell is not None
        rewards = np.array(rewards, dtype=np.float64)
        pos = np.asarray(ended, dtype=np.intp)
        fall = pos[rewards[pos] == sh.fall_reward]
        self.results.fell[self.live[fall]] = True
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
        return self.results


def keep_rows(keep: np.ndarray, arrays: Sequence[np.ndarray]) -> list[np.ndarray]:
    """The rows where the boolean mask `keep` is true of each array (rows = first axis), moved to
    the front of that array in place, in order, and returned as its leading rows (views: the
    arrays must be the caller's own). The compiled step moves its arrays' rows the same way."""
    m = int(np.count_nonzero(keep))
    kept = []
    for a in arrays:
        a[:m] = a[keep]
        kept.append(a[:m])
    return kept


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


def _acts_dtype(
    adapter: Adapter, act_dtype: Any, arrays: bool, leaf: str
) -> tuple[Any, np.ndarray | None, np.ndarray | None]:
    """The dtype in which the compiled step writes `_action_map`'s actions, with the clip's bounds:
    int32 for discrete actions (int32 arrays, or Python ints), float32 for float32 Box actions
    that are clipped, else float64: the outputs, mapped by `_action_map` (perceptron leaves
    too, after numpy's sigmoid: C's `exp` is not numpy's)."""
    if leaf == "perceptron":
        return np.float64, None, None
    if adapter.discrete:
        return (np.int32, None, None) if not arrays or np.dtype(act_dtype) == np.int32 else (np.float64, None, None)
    if not adapter.rescale and np.dtype(act_dtype) == np.float32:
        low = np.ascontiguousarray(adapter.act_low, dtype=np.float64)
        high = np.ascontiguousarray(adapter.act_high, dtype=np.float64)
        return np.float32, low, high
    return np.float64, None, None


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
