"""How fast is a generation, and where does its time go? (issue 5, "Speed").

    python benchmarks/bench_fitness.py            # full run: several minutes on 2 cores
    python benchmarks/bench_fitness.py --quick    # seconds; checks that it works, not timing

Four measurements, each side by side in one process so that a busy machine slows both
sides alike; every timed pair is repeated `--repeats` times, interleaved, and the median of
the per-repeat ratios is reported (raw times are medians too).

1. Policy overhead (CPU time of the benchmark process). A population of `--population`
   complete depth-3 trees (15 nodes, linear leaves), drawn like CMA-ES's first generation
   (the initial tree plus sigma0 = 0.5 Gaussian noise), runs `--episodes` episodes each;
   on LunarLander-v3 also a later generation (the trained tree of tests/data grown to 15
   nodes, plus 0.05 noise: longer, more even episodes). The actions it took are recorded once
   and then replayed without any policy ("raw env stepping": the same envs, seeds,
   episodes and lockstep loop, minus the tree); the full fitness evaluation
   (`GymRunner.run`) runs the same episodes. Ratio = full steps/s over raw steps/s.
2. Workers. `Evaluator(workers=1)` against `Evaluator(workers=2)` on the same population;
   the results must be identical. Beside it, the machine's own ceiling: the same CPU work
   that shares nothing, in one process against two (`machine_ceiling`), and the bound that
   the row sharing itself sets for the population's episode lengths (`schedule_bound`).
3. Backends. `backend="gymnasium"` against `backend="envpool"` (skipped when envpool is not
   installed). Different simulators run different episodes, so both the generation time
   and the throughput (env steps/s) are shown; the target is on the generation time.
4. CMA-ES. The largest tree the thesis config allows (`--max-nodes` 31, linear leaves, on
   BipedalWalker-v3), with pycma's default population for that many weights: the time of
   its ask + tell against the time of evaluating one generation of it.

The summary lines at the end compare each figure to its target.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from tree_es import fitness
from tree_es.compiled import TreeLayout
from tree_es.config import TrainConfig
from tree_es.fitness import Evaluator, episode_seeds
from tree_es.modelfile import load_model
from tree_es.policy import make_env
from tree_es.runners import RowSource
from tree_es.runners.envpool import step_calls
from tree_es.runners.gym import GymRunner
from tree_es.tree import Tree

TARGETS = {
    "policy": 0.9,  # full evaluation steps/s >= 0.9 x raw env stepping
    "workers": 1.9,  # 2 workers >= 1.9 x one worker (issue 11)
    "envpool": 3.0,  # envpool generation >= 3 x faster than gymnasium
    "envpool_policy": 0.95,  # envpool with no policy / the full envpool generation (issue 11)
    "cma": 0.05,  # CMA-ES ask + tell < 5 % of a generation
}


@dataclass
class Figure:
    """One summary line: a measured value against its target."""

    name: str
    value: float | None
    target: float
    higher_is_better: bool = True
    note: str = ""

    def line(self, verdict: bool = True) -> str:
        if self.value is None:
            return f"  {self.name:<52s}  skipped  ({self.note})"
        ok = self.value >= self.target if self.higher_is_better else self.value < self.target
        sign = ">=" if self.higher_is_better else "<"
        shown = f"{self.value:.1%}" if not self.higher_is_better else f"{self.value:.3f}"
        target = f"{self.target:.0%}" if not self.higher_is_better else f"{self.target:g}"
        extra = f"  ({self.note})" if self.note else ""
        mark = ("PASS" if ok else "FAIL") if verdict else "(quick mode: no verdict)"
        return f"  {self.name:<52s} {shown:>7s}  target {sign} {target:<5s} {mark}{extra}"


# ---- populations ----------------------------------------------------------------------------------
def population(
    env_id: str, env_kwargs: dict, depth: int, P: int, seed: int, sigma: float = 0.5
) -> tuple[TreeLayout, np.ndarray]:
    """A complete tree of `depth` with linear leaves and P weight vectors around it."""
    env = make_env(env_id, env_kwargs)
    n_in = env.observation_space.shape[0]
    space = env.action_space
    n_out = int(space.n) if isinstance(space, gym.spaces.Discrete) else space.shape[0]
    env.close()
    rng = np.random.default_rng(seed)
    tree = Tree.complete(depth, n_in, n_out, "linear", rng, 0.1)
    W = tree.get_weights()[None, :] + sigma * rng.standard_normal((P, tree.n_weights))
    return TreeLayout.of(tree), W


LANDER_TREE = Path(__file__).resolve().parents[1] / "tests" / "data" / "lander_tree.json"


def trained_population(P: int, seed: int, nodes: int = 15, sigma: float = 0.05) -> tuple[TreeLayout, np.ndarray]:
    """A later generation on LunarLander-v3: the stored trained tree (tests/data), grown to
    `nodes` nodes by Algorithm 3 (which keeps what it computes), and P samples around it."""
    model, _ = load_model(LANDER_TREE)
    tree = model.tree.copy()
    rng = np.random.default_rng(seed)
    while tree.n_nodes + 2 <= nodes:
        tree.add_node(rng)
    W = tree.get_weights()[None, :] + sigma * rng.standard_normal((P, tree.n_weights))
    return TreeLayout.of(tree), W


def rows(W: np.ndarray, seeds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The (individual, episode) rows of Evaluator.episodes."""
    return np.repeat(W, len(seeds), axis=0), np.tile(seeds, W.shape[0])


def median_pair(
    a: Callable[[], Any], b: Callable[[], Any], repeats: int, clock: Callable[[], float] = time.perf_counter
) -> tuple[float, float, float]:
    """Time a() and b() alternately; medians of a's and b's times and of the ratios t_a / t_b."""
    ta, tb, ratios = [], [], []
    for _ in range(repeats):
        t0 = clock()
        a()
        t1 = clock()
        b()
        t2 = clock()
        ta.append(t1 - t0)
        tb.append(t2 - t1)
        ratios.append((t1 - t0) / (t2 - t1))
    return statistics.median(ta), statistics.median(tb), statistics.median(ratios)


# ---- 1. raw env stepping vs the full evaluation --------------------------------------------------
class _Recorder(gym.Wrapper):
    """Appends the actions of every episode it runs to a shared log (one list per reset)."""

    def __init__(self, env: gym.Env, log: list[list[Any]]) -> None:
        super().__init__(env)
        self.log = log
        self.actions: list[Any] = []

    def reset(self, **kw: Any) -> Any:
        self.actions = []
        self.log.append(self.actions)
        return self.env.reset(**kw)

    def step(self, action: Any) -> Any:
        self.actions.append(np.array(action, copy=True) if isinstance(action, np.ndarray) else action)
        return self.env.step(action)


class _RecordingRunner(GymRunner):
    """A GymRunner whose `log[k]` holds the actions of the k-th episode started."""

    def __init__(self, *args: Any) -> None:
        self.log: list[list[Any]] = []
        super().__init__(*args)
        self.log.clear()  # drop the probe's reset

    def _new_env(self) -> Any:
        return _Recorder(make_env(self.env_id, self.env_kwargs), self.log)


def replay(runner: GymRunner, seeds: np.ndarray, actions: list[list[Any]]) -> tuple[np.ndarray, int]:
    """Raw env stepping: the recorded actions, in the same lockstep order, no policy.

    The envs come from `runner` exactly as in `GymRunner.run` (reused, or fresh per
    episode for envs that keep state across resets), so the episodes are the same.
    """
    K = len(seeds)
    envs = [runner.episode_env() for _ in range(K)]
    for k in range(K):
        envs[k].reset(seed=int(seeds[k]))
    steps = [env.step for env in envs]
    returns = [0.0] * K
    ends = [len(a) for a in actions]
    live = list(range(K))
    t = 0
    while live:
        for k in live:
            _, r, _, _, _ = steps[k](actions[k][t])
            returns[k] += float(r)
        t += 1
        live = [k for k in live if ends[k] > t]
    for env in envs:
        runner.release(env)
    return np.array(returns), sum(ends)


def bench_policy(
    env_id: str, P: int, E: int, repeats: int, nsteps: int, seed: int, trained: bool = False
) -> tuple[float, str]:
    """Section 1 for one env and population; returns the ratio and a report line."""
    layout, W = trained_population(P, seed) if trained else population(env_id, {}, 3, P, seed)
    seeds = episode_seeds(seed, "train", 1, E)
    row_w, row_s = rows(W, seeds)
    K = len(row_s)
    recorder = _RecordingRunner(env_id, {}, nsteps)
    ref = recorder.run(layout, row_w, row_s)
    actions = recorder.log[:K]  # in one process, rows start in order
    recorder.close()
    runner = GymRunner(env_id, {}, nsteps)
    raw_runner = GymRunner(env_id, {}, nsteps)  # its own envs, same handling
    out: dict[str, Any] = {}

    def full() -> None:
        out["ep"] = runner.run(layout, row_w, row_s)

    def raw() -> None:
        out["raw"] = replay(raw_runner, row_s, actions)

    full()  # warm-up: creates the envs of both runners
    raw()
    # CPU time of this process: both sides run here, and other jobs' preemptions do not count
    t_raw, t_full, ratio = median_pair(raw, full, repeats, time.process_time)
    steps = int(ref.lengths.sum())
    same = np.array_equal(out["ep"].returns, ref.returns) and np.array_equal(out["raw"][0], ref.returns)
    runner.close()
    raw_runner.close()
    kind = "trained" if trained else "first generation"
    median = int(np.median(ref.lengths))
    line = (
        f"{env_id:<18s} {kind:<16s} {K:4d} rows {steps:7d} steps (median episode {median:4d}) | "
        f"raw {steps / t_raw:6.0f} steps/s | full {steps / t_full:6.0f} steps/s | ratio {ratio:.3f} | "
        f"same episodes: {'yes' if same else 'NO'}"
    )
    return ratio, line


# ---- 2. workers -------------------------------------------------------------------------------------
def bench_workers(env_id: str, P: int, E: int, repeats: int, nsteps: int, seed: int) -> tuple[float, str]:
    """Section 2 for one env."""
    layout, W = population(env_id, {}, 3, P, seed)
    seeds = episode_seeds(seed, "train", 2, E)
    with Evaluator(env_id, {}, nsteps, workers=1) as one, Evaluator(env_id, {}, nsteps, workers=2) as two:
        out: dict[int, Any] = {}
        out[1] = one.episodes(layout, W, seeds)  # warm-up: spawns and imports in the worker
        out[2] = two.episodes(layout, W, seeds)
        same = np.array_equal(out[1].returns, out[2].returns) and np.array_equal(out[1].lengths, out[2].lengths)
        t1, t2, ratio = median_pair(
            lambda: one.episodes(layout, W, seeds), lambda: two.episodes(layout, W, seeds), repeats
        )
    steps = int(out[1].lengths.sum())
    line = (
        f"{env_id:<18s} {P}x{E} rows {steps:7d} steps | 1 worker {t1:6.2f} s | 2 workers {t2:6.2f} s | "
        f"speedup {ratio:.2f} | identical: {'yes' if same else 'NO'} | "
        f"the row sharing's model speedup for these lengths {schedule_bound(out[1].lengths):.2f}"
    )
    return ratio, line


def _spin(n: int) -> int:
    """n iterations of pure-Python arithmetic: CPU work that shares nothing between processes."""
    x = 0
    for i in range(n):
        x = (x * 31 + i) % 1_000_003
    return x


def schedule_bound(lengths: np.ndarray, workers: int = 2, reserve: float | None = None) -> float:
    """The speedup that `Evaluator`'s row sharing allows for episodes of these lengths if a
    step's only cost were its live rows' env steps (no fixed cost per step, no messages):
    each process keeps `ceil((1 - RESERVE) K / workers)` rows live and takes the next row
    (in `RowSource`'s order: episode-major for (P, E) lengths) when one ends; a process's time is
    the sum of its live rows over its steps. A model, not a bound: a process with more live
    rows can run each row-step slower (the walker's one worker with 128 rows does), and the
    measured speedup then exceeds it."""
    reserve = fitness.RESERVE if reserve is None else reserve
    flat = np.asarray(lengths).reshape(-1)
    order = RowSource.order(flat.size, np.shape(lengths)[-1] if np.ndim(lengths) == 2 else 1)
    rows = [int(n) for n in (flat if order is None else flat[order])]
    target = max(1, math.ceil((1 - reserve) * len(rows) / workers))
    clock, live, nxt = [0] * workers, [[] for _ in range(workers)], 0
    done = [False] * workers
    while not all(done):
        p = min((c, i) for i, c in enumerate(clock) if not done[i])[1]  # the process that is behind steps next
        take = min(target - len(live[p]), len(rows) - nxt)
        if take > 0:
            live[p] += rows[nxt : nxt + take]
            nxt += take
        if not live[p]:
            done[p] = True
            continue
        clock[p] += len(live[p])
        live[p] = [r - 1 for r in live[p] if r > 1]
    return sum(rows) / max(clock)


def machine_ceiling(repeats: int, seconds: float = 0.2) -> tuple[float, str]:
    """What two processes get on this machine at all: two units of `_spin` in this process,
    one after the other, against one here and one in a spawned process at the same time (the
    Evaluator's arrangement: this process plus a spawned worker). The workers figure can only
    be read against it (a virtual machine's two vCPUs need not be two free cores)."""
    import concurrent.futures
    import multiprocessing

    n = 100_000
    t0 = time.perf_counter()
    _spin(n)
    n = max(1000, int(n * seconds / 2 / (time.perf_counter() - t0)))
    with concurrent.futures.ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
        pool.submit(_spin, 10).result()  # warm-up: spawn and import

        def two() -> None:
            other = pool.submit(_spin, n)
            _spin(n)
            other.result()

        t1, t2, ratio = median_pair(lambda: (_spin(n), _spin(n)), two, repeats)
    line = f"machine            2 x {n} spins  | 1 process  {t1:6.2f} s | 2 processes {t2:6.2f} s | speedup {ratio:.2f}"
    return ratio, line


# ---- 3. backends -----------------------------------------------------------------------------------
PoolLog = list[tuple[np.ndarray, list[tuple[np.ndarray, np.ndarray]]]]


def _envpool_actions(runner: Any, layout: Any, W: np.ndarray, seeds: np.ndarray) -> PoolLog:
    """Every pool of one envpool evaluation, in the order made: its seeds and the (env ids,
    actions) sent to it at each step (one process: all rows are one batch, its pools in flight
    together)."""
    from tree_es.runners import envpool as envpool_backend

    pools: PoolLog = []
    calls = envpool_backend.step_calls

    def make_pool(pool_seeds: np.ndarray) -> Any:
        pools.append((np.array(pool_seeds), []))
        return type(runner).make_pool(runner, pool_seeds)

    def recording_calls(pool: Any) -> tuple[Callable[..., None], Callable[[], Any]]:
        send, recv = calls(pool)
        log = pools[-1][1]  # a lane asks for its calls right after making its pool

        def logged(ids: np.ndarray, acts: np.ndarray) -> None:
            log.append((ids.copy(), np.array(acts)))
            send(ids, acts)

        return logged, recv

    runner.make_pool, envpool_backend.step_calls = make_pool, recording_calls
    try:
        runner.run(layout, W, seeds)
    finally:
        del runner.make_pool
        envpool_backend.step_calls = calls
    return pools


def _replay_pools(runner: Any, pools: PoolLog) -> None:
    """The recorded steps again, no policy: the same pools in flight together, each sent its
    next recorded actions through the runner's own pool calls (`step_calls`) as soon as its
    previous step is back (the runner's order)."""
    lanes = []
    for pool_seeds, log in pools:
        pool = runner.make_pool(pool_seeds)
        pool.reset()
        send, recv = step_calls(pool)
        lanes.append((send, recv, iter(log)))
    live = []
    for lane in lanes:
        send, _, steps = lane
        send(*next(steps))
        live.append(lane)
    while live:
        for lane in list(live):
            send, recv, steps = lane
            recv()
            step = next(steps, None)
            if step is None:
                live.remove(lane)
            else:
                send(*step)


def bench_envpool(
    env_id: str, P: int, E: int, repeats: int, nsteps: int, seed: int
) -> tuple[float | None, float | None, float | None, str]:
    """Section 3 for one env; Nones when envpool is not installed.

    Also times envpool stepping the same episodes with no policy at all (its recorded actions
    replayed into fresh pools with the same seeds, the same pools in flight together, through
    the runner's own pool calls, `runners.envpool.step_calls`): gymnasium's time over that is the speedup a free policy
    would give, the ceiling of the generation speedup, and that time over the full envpool
    generation's, timed side by side, is the share of the generation the simulator itself
    takes (1 = the policy and the lockstep bookkeeping cost nothing).
    """
    try:
        import envpool  # noqa: F401
    except ImportError:
        return None, None, None, "envpool is not installed (pip install -e '.[fast]'): skipped"
    layout, W = population(env_id, {}, 3, P, seed)
    seeds = episode_seeds(seed, "train", 3, E)
    row_w, row_s = rows(W, seeds)
    with Evaluator(env_id, {}, nsteps, backend="gymnasium") as g, Evaluator(env_id, {}, nsteps, backend="envpool") as e:
        steps: dict[str, list[int]] = {"g": [], "e": []}

        def run(ev: Evaluator, key: str) -> None:
            steps[key].append(int(ev.episodes(layout, W, seeds).lengths.sum()))

        run(g, "g")
        run(e, "e")
        t_g, t_e, ratio = median_pair(lambda: run(g, "g"), lambda: run(e, "e"), repeats)
        runner = e.runner
        pools = _envpool_actions(runner, layout, row_w, row_s)

        def replay() -> None:
            _replay_pools(runner, pools)

        replay()  # warm-up
        _, t_free, ceiling = median_pair(lambda: run(g, "g"), replay, repeats)
        t_full, t_free2, over = median_pair(lambda: run(e, "e"), replay, repeats)
        # CPU seconds of this process, envpool's threads included: when the replay already keeps
        # every core busy, a generation cannot take less wall time than its CPU time / cores, so
        # the share cannot exceed the replay's CPU time over the generation's
        c_full, c_free, _ = median_pair(lambda: run(e, "e"), replay, repeats, clock=time.process_time)
        m_full, m_free, _ = median_pair(lambda: run(e, "e"), replay, repeats, clock=time.thread_time)
    share = 1.0 / over  # no-policy time / full envpool generation time, per repeat
    cores = os.cpu_count() or 1
    busy = c_free / t_free2 / cores
    sg, se = steps["g"][-1], steps["e"][-1]
    line = (
        f"{env_id:<18s} {P}x{E} rows | gymnasium {t_g:6.2f} s ({sg / t_g:7.0f} steps/s, {sg} steps) | "
        f"envpool {t_e:6.2f} s ({se / t_e:7.0f} steps/s, {se} steps) | generation speedup {ratio:.2f}, "
        f"throughput speedup {(se / t_e) / (sg / t_g):.2f} | envpool with no policy {t_free:6.2f} s: "
        f"ceiling {ceiling:.2f}\n{'':18s} envpool generation {t_full:6.2f} s vs the same steps with no policy "
        f"{t_free2:6.2f} s: simulator share {share:.3f}\n{'':18s} CPU time: generation {c_full:6.2f} s "
        f"(this thread {m_full:.3f} s), no policy {c_free:6.2f} s (this thread {m_free:.3f} s); the no-policy "
        f"replay keeps {busy:.0%} of {cores} cores busy (were it 100 %, the share could be at most "
        f"{c_free / c_full:.3f})"
    )
    return ratio, ceiling, share, line


# ---- 4. CMA-ES's own time ---------------------------------------------------------------------------
def cma_seconds(n: int, generations: int, seed: int) -> tuple[float, int]:
    """Mean seconds of one ask + tell of pycma (our options) on n weights, and its popsize.

    pycma decomposes its covariance matrix lazily, every few generations (about 15 at
    n = 2000), so the mean over enough generations includes that step's amortised cost.
    """
    import cma

    rng = np.random.default_rng(seed)
    es = cma.CMAEvolutionStrategy(
        np.zeros(n),
        0.5,
        {
            "randn": lambda *s: rng.standard_normal(s),
            "seed": math.nan,
            "verbose": -9,
            "verb_log": 0,
            "verb_disp": 0,
            "verb_filenameprefix": os.devnull,
        },
    )
    lam = es.popsize
    es.tell(es.ask(), list(rng.standard_normal(lam)))  # the first pair allocates
    t0 = time.perf_counter()
    for _ in range(generations):
        X = es.ask()
        es.tell(X, list(rng.standard_normal(lam)))
    return (time.perf_counter() - t0) / generations, lam


def _cma_in_subprocess(n: int, generations: int, seed: int, one_thread: bool) -> tuple[float, int]:
    """`cma_seconds` in a fresh interpreter (BLAS reads its thread count when numpy loads)."""
    env = dict(os.environ)
    if one_thread:
        env.update(OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    out = subprocess.run(
        [sys.executable, os.path.abspath(__file__), "--cma-child", f"{n},{generations},{seed}"],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    t, lam = json.loads(out.strip().splitlines()[-1])
    return float(t), int(lam)


def bench_cma(
    env_id: str, max_nodes: int, E: int, generations: int, nsteps: int, seed: int
) -> tuple[list[Figure], str]:
    """Section 4: CMA-ES ask + tell time against one generation's evaluation."""
    depth = int(math.log2(max_nodes + 1)) - 1  # a complete tree of max_nodes = 2^(depth+1) - 1 nodes
    layout, _ = population(env_id, {}, depth, 1, seed)
    n = layout.n_weights
    t_default, lam = _cma_in_subprocess(n, generations, seed, one_thread=False)
    t_one, _ = _cma_in_subprocess(n, generations, seed, one_thread=True)
    layout, W = population(env_id, {}, depth, lam, seed)
    seeds = episode_seeds(seed, "train", 4, E)
    with Evaluator(env_id, {}, nsteps) as ev:
        t0 = time.perf_counter()
        ep = ev.episodes(layout, W, seeds)
        t_eval = time.perf_counter() - t0
    steps = int(ep.lengths.sum())
    limit = nsteps or gym.spec(env_id).max_episode_steps or steps
    t_full = t_eval / steps * lam * E * limit  # the same rows, every episode at the time limit
    lines = (
        f"{env_id} {layout.n_nodes}-node tree, linear leaves: {n} weights, pycma popsize {lam}, {E} episodes each\n"
        f"  ask+tell: {t_default * 1e3:.0f} ms/generation with BLAS's default threads, {t_one * 1e3:.0f} ms with "
        f"OPENBLAS_NUM_THREADS=1 (means over {generations} generations)\n"
        f"  evaluation of this generation (CMA-ES's first, 1 worker): {t_eval:.2f} s, {steps} steps "
        f"(mean episode {steps / (lam * E):.0f} steps)\n"
        f"  CMA-ES share: {t_default / (t_default + t_eval):.1%} (default threads), {t_one / (t_one + t_eval):.1%} "
        f"(1 thread); with every episode at the {limit}-step limit: {t_default / (t_default + t_full):.1%}, "
        f"{t_one / (t_one + t_full):.1%}"
    )
    figures = [
        Figure(
            f"CMA-ES share, {layout.n_nodes} nodes, default BLAS threads",
            t_default / (t_default + t_eval),
            TARGETS["cma"],
            higher_is_better=False,
        ),
        Figure(
            f"CMA-ES share, {layout.n_nodes} nodes, OPENBLAS_NUM_THREADS=1",
            t_one / (t_one + t_eval),
            TARGETS["cma"],
            higher_is_better=False,
        ),
    ]
    return figures, lines


# ---- main -------------------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    """Options of the benchmark."""
    p = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.ArgumentDefaultsHelpFormatter
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="tiny sizes and step limits: checks that everything runs (seconds); the figures mean nothing",
    )
    p.add_argument("--population", type=int, default=32, help="individuals per generation")
    p.add_argument("--episodes", type=int, default=4, help="episodes per individual")
    p.add_argument("--repeats", type=int, default=5, help="timed repetitions of every pair (median reported)")
    p.add_argument("--envs", default="LunarLander-v3,BipedalWalker-v3", help="envs of the policy-overhead section")
    p.add_argument("--workers-envs", default="LunarLander-v3,BipedalWalker-v3", help="envs of the workers section")
    p.add_argument(
        "--envpool-envs",
        default="LunarLander-v3,BipedalWalker-v3",
        help="envs of the envpool section (the target is on LunarLander-v3)",
    )
    p.add_argument("--max-nodes", type=int, default=31, help="largest tree of the thesis config (CMA-ES section)")
    p.add_argument(
        "--cma-generations", type=int, default=45, help="ask/tell generations timed (several covariance decompositions)"
    )
    p.add_argument(
        "--cma-episodes",
        type=int,
        default=TrainConfig().episodes,
        help="episodes per individual in the CMA-ES section (default: TrainConfig's, which the thesis config uses)",
    )
    p.add_argument(
        "--reserve",
        type=float,
        default=None,
        help="share of a call's rows the workers leave untaken at the start (default: tree_es.fitness.RESERVE)",
    )
    p.add_argument("--skip", default="", help="comma-separated sections to skip: policy, workers, envpool, cma")
    p.add_argument("--seed", type=int, default=0, help="seed of the populations and episode seeds")
    p.add_argument(
        "--python-loop",
        action="store_true",
        help="step envpool's lanes in the Python loop (the compiled loop's reference): what compiling it gains",
    )
    p.add_argument("--cma-child", default="", help=argparse.SUPPRESS)
    return p


def _policy_section(args: argparse.Namespace, nsteps: int) -> list[Figure]:
    print(
        "\n## 1. raw env stepping (recorded actions, no policy) vs full fitness evaluation, 15-node "
        "linear-leaf trees (CPU time)"
    )
    figures = []
    for env_id in [e for e in args.envs.split(",") if e]:
        ratio, line = bench_policy(env_id, args.population, args.episodes, args.repeats, nsteps, args.seed)
        print(line, flush=True)
        figures.append(Figure(f"policy: full / raw steps/s, {env_id}", ratio, TARGETS["policy"]))
        if env_id == "LunarLander-v3":  # a later generation too: longer, more even episodes
            ratio, line = bench_policy(env_id, args.population, args.episodes, args.repeats, nsteps, args.seed, True)
            print(line, flush=True)
            figures.append(Figure(f"policy: full / raw steps/s, {env_id} trained", ratio, TARGETS["policy"]))
    return figures


def _workers_section(args: argparse.Namespace, nsteps: int) -> list[Figure]:
    print("\n## 2. one worker vs two workers")
    ceiling, line = machine_ceiling(args.repeats)
    print(line, flush=True)
    figures = []
    for env_id in [e for e in args.workers_envs.split(",") if e]:
        ratio, line = bench_workers(env_id, args.population, args.episodes, args.repeats, nsteps, args.seed)
        print(line, flush=True)
        note = f"two processes of pure CPU work on this machine: {ceiling:.2f}"
        figures.append(Figure(f"workers: 2 vs 1 speedup, {env_id}", ratio, TARGETS["workers"], note=note))
    return figures


def _envpool_section(args: argparse.Namespace, nsteps: int) -> list[Figure]:
    print("\n## 3. gymnasium vs envpool (1 process each; envpool with one thread per core)")
    figures = []
    for env_id in [e for e in args.envpool_envs.split(",") if e]:
        ratio, ceiling, share, line = bench_envpool(
            env_id, args.population, args.episodes, args.repeats, nsteps, args.seed
        )
        print(line, flush=True)
        if env_id == "LunarLander-v3" or ratio is None:
            note = "envpool not installed" if ratio is None else f"with no policy at all: {ceiling:.2f}"
            figures.append(Figure(f"envpool: generation speedup, {env_id}", ratio, TARGETS["envpool"], note=note))
        if share is not None:
            figures.append(
                Figure(f"envpool: no-policy / full generation time, {env_id}", share, TARGETS["envpool_policy"])
            )
        if ratio is None:
            break
    return figures


def _cma_section(args: argparse.Namespace, nsteps: int) -> list[Figure]:
    print("\n## 4. CMA-ES ask + tell at the largest tree")
    figs, lines = bench_cma(
        "BipedalWalker-v3", args.max_nodes, args.cma_episodes, args.cma_generations, nsteps, args.seed
    )
    print(lines, flush=True)
    return figs


SECTIONS = {"policy": _policy_section, "workers": _workers_section, "envpool": _envpool_section, "cma": _cma_section}


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark and print the report; returns 0 (the figures are informative)."""
    args = build_parser().parse_args(argv)
    if args.cma_child:  # internal: one CMA-ES timing, printed as JSON for the parent
        n, generations, seed = (int(x) for x in args.cma_child.split(","))
        print(json.dumps(cma_seconds(n, generations, seed)))
        return 0
    nsteps = 0
    if args.quick:
        args.population, args.episodes, args.repeats = 2, 2, 1
        args.max_nodes, args.cma_generations, args.cma_episodes = 7, 2, 1
        args.envs = args.workers_envs = args.envpool_envs = "LunarLander-v3"
        nsteps = 30
    skip = {s.strip() for s in args.skip.split(",") if s.strip()}
    if args.reserve is not None:
        fitness.RESERVE = args.reserve  # read by Evaluator.episodes at every call
    if args.python_loop:
        from tree_es.runners import envpool as envpool_backend

        envpool_backend.COMPILED_LOOP = False  # read at every batch; the workers are not in section 3
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(
        f"# tree-es fitness benchmark: {os.cpu_count()} cores, load average {load:.2f} at start, "
        f"population {args.population} x {args.episodes} episodes, {args.repeats} repeats, "
        f"workers' reserve {fitness.RESERVE:g}, envpool lanes in the {'Python' if args.python_loop else 'compiled'} loop"
        f"{', QUICK mode (figures meaningless)' if args.quick else ''}"
    )
    figures: list[Figure] = []
    for name, section in SECTIONS.items():
        if name not in skip:
            figures += section(args, nsteps)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"\n## summary (load average {load:.2f} at the end)")
    for f in figures:
        print(f.line(verdict=not args.quick))
    return 0


if __name__ == "__main__":
    sys.exit(main())
