"""The fitness loop (thesis 2.1, Algorithm 1), run for a whole population at once.

Algorithm 1 for one individual: reset the env with a seed, set the weights, step up to
`nsteps` times choosing actions with the model, sum the rewards, stop when the episode
terminates or is truncated. `Evaluator` runs it for every (individual, episode) pair of a
generation, in lockstep, with a simulator runner (`tree_es.runners`) in this process and
in `workers - 1` spawned ones, which take rows from a shared counter, so a process whose
episodes end early takes more of them. An episode depends on its weights and seed alone,
so the results do not depend on how rows are grouped or spread over workers.

Episode seeds come from the run seed through `episode_seeds`: within a generation every
individual sees the same seeds, each generation gets new ones, and the validation and test
seeds can never equal a training seed (the purpose is encoded in the low two bits).
"""

from __future__ import annotations

import math
import multiprocessing
import signal
from concurrent.futures import ProcessPoolExecutor, wait
from typing import Any

import numpy as np

from . import blas
from .config import FALL_REWARD, FORWARD_VELOCITY, TrainConfig
from .runners import Aborted, Control, EnvError, Episodes, RowSource, Runner, Shaping, make_runner

__all__ = [
    "PURPOSES",
    "Aborted",
    "EnvError",
    "Episodes",
    "Evaluator",
    "episode_seeds",
    "fitness",
    "run_to_end",
    "shaping",
]

PURPOSES = {"train": 0, "validation": 1, "test": 2}


def shaping(config: TrainConfig, training: bool) -> Shaping | None:
    """How `config`'s episodes are watched: for a walker, its distance and falls are recorded
    (test episodes) and, in training only, its episodes shaped by `fall_penalty` and
    `progress_steps`; None for other envs and for unshaped training (the compiled step)."""
    velocity = FORWARD_VELOCITY.get(config.env)
    if velocity is None or (training and not config.shapes_training):
        return None
    if not training:
        return Shaping(velocity, FALL_REWARD)
    return Shaping(velocity, FALL_REWARD, config.fall_penalty, config.progress_steps)


def episode_seeds(run_seed: int, purpose: str, index: int, n: int) -> np.ndarray:
    """`n` episode seeds for `purpose` ("train" with index = generation, "validation",
    "test"), derived from the run seed; seeds of different purposes never coincide."""
    code = PURPOSES[purpose]
    state = np.random.SeedSequence([run_seed, code, index]).generate_state(n, dtype=np.uint32)
    return ((state.astype(np.int64) >> 2) << 2) | code


# ---- worker processes -------------------------------------------------------------------------
#: share of the rows a process does not take at the start, kept for whichever process is
#: free first (balances long and short episodes across processes)
RESERVE = 0.25

_WORKER_RUNNER: Runner | None = None
_WORKER_COUNTER: Any = None


def _worker_init(
    backend: str,
    env_id: str,
    env_kwargs: dict,
    nsteps: int,
    counter: Any,
    obs_scaling: str,
    control: Control,
    wrappers: tuple = (),
) -> None:
    global _WORKER_RUNNER, _WORKER_COUNTER
    blas.one_thread()  # inherited through the environment too; pinned again in case BLAS loaded first
    # a signal to the process group stops the evaluation through `control`, set by the parent
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)
    _WORKER_RUNNER = make_runner(backend, env_id, env_kwargs, nsteps, obs_scaling, wrappers)
    _WORKER_RUNNER.control = control
    _WORKER_COUNTER = counter


def _rows(weights: np.ndarray, seeds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The (individual, episode) rows of a call: row k = individual k // E on seed k % E."""
    E = len(seeds)
    return np.repeat(weights, E, axis=0), np.tile(np.asarray(seeds), weights.shape[0])


def _worker_share(
    layout: Any,
    weights: np.ndarray,
    seeds: np.ndarray,
    count: bool,
    target: int,
    collect: bool = False,
    shaping: Shaping | None = None,
) -> tuple[np.ndarray, Episodes]:
    """A worker's part of a call: the individuals and episode seeds come once (the rows are
    made here, so a call pickles E times fewer weights); rows are taken from the shared counter."""
    assert _WORKER_RUNNER is not None
    row_w, row_s = _rows(weights, seeds)
    source = RowSource(len(row_s), target, _WORKER_COUNTER, len(seeds))
    try:
        return _WORKER_RUNNER.run_rows(layout, row_w, row_s, count, source, collect, shaping)
    except Aborted:
        source.take(len(row_s))  # drain the counter, so the next call starts clean
        raise


class Evaluator:
    """Evaluates populations on episode seeds with `workers` processes (1 = in-process).

    With `workers` = n > 1, this process and n - 1 spawned ones share the rows: each keeps
    about (1 - RESERVE) / n of them live and takes the next untaken row when one of its
    episodes ends (handed out episode-major: `RowSource`). `control` is shared with every
    process: `control.stop()` (from a signal handler) aborts the running evaluation at its
    next step, and `step_limit` aborts an evaluation that would pass the step budget; both
    raise `Aborted`.
    """

    def __init__(
        self,
        env_id: str,
        env_kwargs: dict,
        nsteps: int = 0,
        backend: str = "gymnasium",
        workers: int = 1,
        obs_scaling: str = "none",
        wrappers: tuple = (),
    ) -> None:
        self.workers = max(1, int(workers))
        blas.one_thread()  # results independent of the job's threads (tree_es.blas), workers included
        self.backend = backend
        ctx = multiprocessing.get_context("spawn")
        self.control = Control(ctx)
        self.runner = make_runner(backend, env_id, env_kwargs, nsteps, obs_scaling, tuple(wrappers))
        self.runner.control = self.control
        self.pool: ProcessPoolExecutor | None = None
        self.counter: Any = None
        if self.workers > 1:
            self.counter = ctx.Value("q", 0)
            self.pool = ProcessPoolExecutor(
                self.workers - 1,
                mp_context=ctx,
                initializer=_worker_init,
                initargs=(
                    backend,
                    env_id,
                    dict(env_kwargs),
                    nsteps,
                    self.counter,
                    obs_scaling,
                    self.control,
                    tuple(wrappers),
                ),
            )

    def adapter(self, leaf: str) -> Any:
        """The adapter of the evaluated env."""
        return self.runner.adapter(leaf)

    def episodes(
        self,
        layout: Any,
        weights: np.ndarray,
        seeds: np.ndarray,
        count: bool = False,
        collect: bool = False,
        step_limit: int = 0,
        shaping: Shaping | None = None,
    ) -> Episodes:
        """Every individual (row of `weights`) on every seed; results shaped (P, E). `collect`
        adds per-row observation sums (`Episodes.obs_moments`); `step_limit` > 0 aborts
        (`Aborted("budget")`) once the evaluation has taken more env steps than that;
        `shaping` watches walker episodes (distance, falls) and in training may change them."""
        weights = np.atleast_2d(weights)
        P, E = weights.shape[0], len(seeds)
        K = P * E
        row_w, row_s = _rows(weights, seeds)
        self.control.begin(step_limit)
        if self.pool is None or K < 2:
            return _within(self.runner.run(layout, row_w, row_s, count, collect, shaping), step_limit).reshape(P, E)
        with self.counter.get_lock():
            self.counter.value = 0
        target = math.ceil((1 - RESERVE) * K / self.workers)
        futures = [
            self.pool.submit(_worker_share, layout, weights, seeds, count, target, collect, shaping)
            for _ in range(self.workers - 1)
        ]
        source = RowSource(K, target, self.counter, E)
        try:
            mine = self.runner.run_rows(layout, row_w, row_s, count, source, collect, shaping)
        except BaseException:
            source.take(K)  # nobody starts another row of this call
            wait(futures)  # the workers stop before the next call resets the counter
            raise
        parts = [mine] + [f.result() for f in futures]
        return _within(_merge(parts, K), step_limit).reshape(P, E)

    def close(self) -> None:
        """Stop the workers and close the envs."""
        if self.pool is not None:
            self.pool.shutdown(cancel_futures=True)
            self.pool = None
        self.runner.close()

    def __enter__(self) -> Evaluator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _within(ep: Episodes, step_limit: int) -> Episodes:
    """`ep`, or `Aborted("budget")` when it took more than `step_limit` (> 0) env steps: the
    processes' shared count may miss steps when they race, the exact total never does."""
    if step_limit and int(ep.lengths.sum()) > step_limit:
        raise Aborted("budget")
    return ep


def _merge(parts: list[tuple[np.ndarray, Episodes]], K: int) -> Episodes:
    """One Episodes from the processes' (rows run, results) pairs."""
    merged = Episodes(np.zeros(K), np.zeros(K, dtype=np.int64), np.zeros(K, dtype=bool))
    seen = np.zeros(K, dtype=bool)
    for rows, ep in parts:
        merged.returns[rows], merged.lengths[rows], merged.nonfinite[rows] = (
            ep.returns[rows],
            ep.lengths[rows],
            ep.nonfinite[rows],
        )
        if ep.counts is not None:
            if merged.counts is None:
                merged.counts = np.zeros((K, ep.counts.shape[1]), dtype=np.int64)
            merged.counts[rows] = ep.counts[rows]
        if ep.obs_sum is not None and ep.obs_sq is not None:
            if merged.obs_sum is None or merged.obs_sq is None:
                merged.obs_sum, merged.obs_sq = np.zeros((K, ep.obs_sum.shape[1])), np.zeros((K, ep.obs_sum.shape[1]))
            merged.obs_sum[rows], merged.obs_sq[rows] = ep.obs_sum[rows], ep.obs_sq[rows]
        for name in ("distance", "fell"):
            part = getattr(ep, name)
            if part is not None:
                if getattr(merged, name) is None:
                    setattr(merged, name, np.zeros(K, dtype=part.dtype))
                getattr(merged, name)[rows] = part[rows]
        seen[rows] = True
    if not seen.all():  # cannot happen: the workers drain the counter before returning
        raise RuntimeError(f"rows {np.flatnonzero(~seen).tolist()[:10]} were not evaluated")
    return merged


def fitness(ep: Episodes) -> tuple[np.ndarray, np.ndarray]:
    """Mean return per individual and a mask of individuals hit by non-finite values."""
    broken = np.asarray(ep.nonfinite.any(axis=1))
    with np.errstate(invalid="ignore"):
        f = ep.returns.mean(axis=1)
    f = np.where(broken, -np.inf, f)
    return f, broken


def run_to_end(evaluator: Evaluator, *args: Any, **kwargs: Any) -> Episodes:
    """`evaluator.episodes` run to its end even when a signal arrives: a generation's
    validation and growth come after CMA-ES was told, so they cannot be rolled back; the
    signal stays remembered (`signals.SignalFlag`) and the loop stops once the generation is whole."""
    while True:
        try:
            return evaluator.episodes(*args, **kwargs)
        except Aborted as stop:
            if stop.reason != "signal":
                raise
            control = getattr(evaluator, "control", None)
            if control is not None and hasattr(control, "clear"):
                control.clear()
