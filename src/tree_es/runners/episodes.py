"""What a lockstep run is handed, obeys and gives back (thesis 2.1, Algorithm 1): the rows of an
evaluation (`RowSource`), the flags its processes share (`Control`: a stop, a step budget), the
per-episode results (`Episodes`) and how a walker's episodes are watched (`Shaping`).

Every (individual, episode) pair of an evaluation is a *row*; `lockstep.Lockstep` steps the
live rows of a process together and books their results here.
"""

from __future__ import annotations

import math
import multiprocessing
from dataclasses import dataclass
from typing import Any

import numpy as np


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
