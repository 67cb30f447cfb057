"""The search: CMA-ES over the flat weight vector, growing the tree on stagnation (thesis 1.2.2, 2.3.3).

One loop serves every model (tree, linear, mlp). Each generation: ask CMA-ES for a
population, score it on the generation's training episodes (Algorithm 1, `fitness`), tell
CMA-ES the (negated) scores. Every `validate_every` generations the generation's best and
CMA-ES's mean are scored on fixed validation episodes; the best of all of those is the
incumbent, the model the run returns, so a lucky training episode cannot win.

Architecture search: when the best training score has not improved by more than
`min_delta` for `patience` generations (or pycma itself reports a stop), the tree grows
by `Tree.add_node` (Algorithm 3) from the best validated weights of its current shape;
growth is function-preserving, so the new, larger weight vector starts where the old one
ended, and CMA-ES restarts from it (growth.py). Models that cannot grow restart CMA-ES at
the same point instead, with the restart schedule's population and step size.

The whole state is checkpointed (checkpoint.py: a pickle signed with this user's key) every
`checkpoint_every` generations and on SIGTERM/SIGINT; running the same command again resumes
and gives the same files.
"""

from __future__ import annotations

import contextlib
import importlib.util
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from . import checkpoint, safeio
from .checkpoint import CheckpointMismatch, save_checkpoint
from .config import TrainConfig
from .finish import finish, scaling_of
from .fitness import Aborted, Evaluator, episode_seeds, fitness, run_to_end, shaping
from .growth import grow_or_restart, start_cma, stream
from .models import build_model
from .normalize import RunningStats
from .optimizer import Restarts
from .policy import env_spec_info, solve_threshold
from .progress import RunProgress, progress_period
from .records import part_path, remove_stale_parts
from .signals import Interrupted, SignalFlag
from .state import State
from .validate import RunLock, check_out_name, check_resources, check_run_paths

#: stand-in fitness CMA-ES is told for individuals hit by non-finite rewards/observations
WORST = -1e300


# ---- checkpoints (tree_es.checkpoint) -----------------------------------------------------------
def load_checkpoint(path: Path, config: TrainConfig) -> State:
    """The State in a checkpoint written by this code, for exactly this config (see checkpoint.py)."""
    return checkpoint.load_checkpoint(path, config, State)


def _start(
    config: TrainConfig, evaluator: Evaluator, ckpt: Path, fresh: bool, on_mismatch: str
) -> tuple[State, int | None]:
    """The state to continue from (a checkpoint) or a fresh one, and the generation resumed from.

    A refused checkpoint raises, or with ``on_mismatch="move"`` (the pipeline) is renamed
    aside, never deleted, and the run starts fresh with a line on stderr (the job's log)."""
    if ckpt.exists() and not fresh:
        try:
            state = load_checkpoint(ckpt, config)
            return state, state.generation
        except CheckpointMismatch as err:
            if on_mismatch != "move":
                raise
            moved = checkpoint.move_aside(ckpt)
            print(
                f"{str(err).split('; move ')[0]}; moved it to {moved} and starting fresh", file=sys.stderr, flush=True
            )
    return _initial_state(config, evaluator), None


# ---- the loop ----------------------------------------------------------------------------------
def _initial_state(config: TrainConfig, evaluator: Evaluator) -> State:
    adapter = evaluator.adapter(config.leaf)
    model = build_model(
        config.model,
        adapter.n_inputs,
        adapter.n_outputs,
        stream(config, "init"),
        leaf=config.leaf,
        init_depth=config.init_depth,
        hidden=config.hidden,
        init_scale=config.init_scale,
    )
    schedule = Restarts(config.restarts)
    x0 = model.get_weights()
    opt = start_cma(config, x0, config.sigma0, 0, schedule.population(config.optimizer_settings(), len(x0)))
    stats = RunningStats(adapter.n_inputs) if config.obs_scaling == "running" else None
    return State(
        generation=0,
        opt=opt,
        model=model,
        growth_rng=stream(config, "growth"),
        schedule=schedule,
        restart_rng=stream(config, "restart"),
        obs_stats=stats,
    )


def _validate(config: TrainConfig, evaluator: Evaluator, state: State, candidates: np.ndarray) -> float:
    """Score candidates on the validation seeds; update the incumbent and the shape's best."""
    seeds = episode_seeds(config.seed, "validation", 0, config.val_episodes)
    raw = state.raw(candidates)
    ep = run_to_end(evaluator, state.model.layout(), raw, seeds)
    state.val_env_steps += int(ep.lengths.sum())
    scores, _ = fitness(ep)
    i = int(np.argmax(scores))
    val = float(scores[i])
    se = float(np.std(ep.returns[i]) / np.sqrt(ep.returns.shape[1]))
    if state.current_best is None or val > state.current_best[1]:
        state.current_best = (candidates[i].copy(), val)
    if state.incumbent is None or val > state.incumbent["val"]:
        snapshot = state.model.copy()
        snapshot.set_weights(raw[i])  # raw units: the saved model needs no normalizer
        state.incumbent = {"model": snapshot.to_dict(), "val": val, "val_se": se, "generation": state.generation}
        state.inc_stall = 0
    return val


def training_backend(backend: str) -> str:
    """`backend`, or gymnasium with a one-line notice when envpool is asked for but not installed
    (it has wheels for Linux x86_64 only); run.json records which one trained."""
    if backend == "envpool" and importlib.util.find_spec("envpool") is None:
        sys.stderr.write(
            "tree-es: envpool is not installed here, training on gymnasium instead "
            "(the README's locked install has it on Linux x86_64)\n"
        )
        return "gymnasium"
    return backend


def _budget_left(config: TrainConfig, state: State) -> bool:
    if config.max_env_steps and state.env_steps >= config.max_env_steps:
        state.stop_reason = "max_env_steps"
        return False
    if config.max_generations and state.generation >= config.max_generations:
        state.stop_reason = "max_generations"
        return False
    if config.stop_on_solve and state.confidently_solved:
        state.stop_reason = "solved"
        return False
    return True


def _check_solved(state: State, threshold: float, t0: float) -> None:
    """Record when the incumbent first reached the threshold, and whether it did by one SE."""
    assert state.incumbent is not None  # validation has run
    inc_val = state.incumbent["val"]
    if state.solved_steps is None and not math.isnan(threshold) and inc_val >= threshold:
        state.solved_steps = state.env_steps
        state.solved_wall = state.wall + (time.perf_counter() - t0)
        state.solved_generation = state.generation
    if not math.isnan(threshold) and inc_val - state.incumbent["val_se"] >= threshold:
        state.confidently_solved = True


def _out_of_budget(config: TrainConfig, evaluator: Evaluator, state: State, threshold: float, t0: float) -> None:
    """The generation that would pass the budget was dropped: spend the budget, validate the mean."""
    state.env_steps = config.max_env_steps
    _validate(config, evaluator, state, state.opt.mean[None, :])
    _check_solved(state, threshold, t0)
    _budget_left(config, state)  # records the stop reason


def _scored_generation(
    config: TrainConfig, evaluator: Evaluator, state: State, threshold: float, t0: float
) -> tuple[np.ndarray, Any, np.ndarray, np.ndarray] | None:
    """Ask CMA-ES, play the generation's training episodes, tell CMA-ES; (X, episodes,
    scores, broken), or None when the generation was dropped for the budget.

    An evaluation stopped by a signal or by the step budget (`Aborted`) leaves no trace:
    the state is as before the generation (pycma's sampler included), so a checkpoint
    written then resumes into exactly the uninterrupted run. A generation that would pass
    `max_env_steps` is dropped (the budget counts as spent, and CMA-ES's mean is validated
    once more), so no run trains on more than its budget.
    """
    opt_before = state.opt.copy()  # ask() draws from the sampler: keep the state to roll back to
    state.generation += 1
    X = state.opt.ask()
    limit = config.max_env_steps - state.env_steps if config.max_env_steps else 0
    seeds = episode_seeds(config.seed, "train", state.generation, config.episodes)
    try:
        ep = evaluator.episodes(
            state.model.layout(),
            state.raw(X),
            seeds,
            collect=state.obs_stats is not None,
            step_limit=limit,
            shaping=shaping(config, training=True),
        )
    except Aborted as stop:  # the evaluator counts the steps exactly (fitness.Evaluator.episodes)
        state.generation -= 1
        state.opt = opt_before
        if stop.reason == "signal":
            raise
        _out_of_budget(config, evaluator, state, threshold, t0)
        return None
    scores, broken = fitness(ep)
    finite = scores[np.isfinite(scores)]
    worst = (finite.min() - 1.0) if finite.size else WORST
    state.opt.tell(X, -np.where(broken, worst, scores))
    state.schedule.spend(X.shape[0])
    state.env_steps += int(ep.lengths.sum())
    state.evaluations += X.shape[0]
    state.nonfinite += int(ep.nonfinite.sum())
    return X, ep, scores, broken


def _generation(config: TrainConfig, evaluator: Evaluator, state: State, threshold: float, t0: float) -> dict | None:
    """One generation: ask/evaluate/tell (`_scored_generation`), stagnation, validation,
    growth; returns the log row (None if the generation was dropped for the budget)."""
    scored = _scored_generation(config, evaluator, state, threshold, t0)
    if scored is None:
        return None
    X, ep, scores, broken = scored
    gen = state.generation
    finite = scores[np.isfinite(scores)]
    best_i = int(np.argmax(np.where(broken, -np.inf, scores)))
    gen_best = float(scores[best_i]) if finite.size else -math.inf
    state.best_so_far = max(state.best_so_far, gen_best)
    can_grow = config.grows and state.model.can_grow(config.max_nodes)
    if config.stagnation == "train" and gen_best > state.ref_score + config.min_delta:
        state.ref_score, state.stall = gen_best, 0
    else:
        state.stall += 1
    stops = state.opt.stop()  # pycma's termination reasons, e.g. {"tolfun": 1e-11}
    state.inc_stall += 1
    out_of_budget = not _budget_left(config, state)
    val = math.nan
    due = gen == 1 or gen % config.validate_every == 0 or bool(stops) or out_of_budget
    if due or (can_grow and state.stall >= config.patience):
        val = _validate(config, evaluator, state, np.stack([X[best_i], state.opt.mean]))
        if config.stagnation == "validation" and val > state.ref_score + config.min_delta:
            state.ref_score, state.stall = val, 0
        _check_solved(state, threshold, t0)
    # stagnation only matters to a model that can still grow; the others keep their
    # CMA-ES state (restarting would throw away its covariance) until pycma itself stops
    stagnated = can_grow and state.stall >= config.patience
    # a model that cannot grow restarts when its incumbent has stalled (restart_patience)
    stalled = not can_grow and bool(config.restart_patience) and state.inc_stall >= config.restart_patience
    row = {
        "generation": gen,
        "evaluations": state.evaluations,
        "env_steps": state.env_steps,
        "wall_s": round(state.wall + (time.perf_counter() - t0), 3),
        "best": gen_best,
        "mean": float(finite.mean()) if finite.size else math.nan,
        "std": float(finite.std()) if finite.size else math.nan,
        "best_so_far": state.best_so_far,
        "val_score": val,
        "incumbent_val": state.incumbent["val"] if state.incumbent else math.nan,
        "sigma": state.opt.sigma,
        "popsize": X.shape[0],
        "n_nodes": state.model.n_nodes,
        "depth": state.model.depth,
        "n_weights": state.model.n_weights,
        "grew": False,
        "restarted": False,
        "nonfinite": int(ep.nonfinite.sum()),
        "cma_stop": " ".join(sorted(stops)),
    }
    if (stagnated or stalled or stops) and _budget_left(config, state):
        row["grew"] = grow_or_restart(config, evaluator, state)
        row["restarted"] = True  # growing restarts CMA-ES too
    moments = ep.obs_moments()
    if state.obs_stats is not None and moments is not None:  # next generation reads the new statistics
        state.obs_stats.update(*moments)
    return row


def _evaluator(config: TrainConfig, workers: int) -> Evaluator:
    """The training evaluator: the config's env and backend, raw observations for running scaling."""
    return Evaluator(
        config.env,
        config.env_kwargs,
        config.nsteps,
        training_backend(config.backend),
        workers,
        obs_scaling=scaling_of(config),
        wrappers=config.wrappers,
    )


def train(
    config: TrainConfig,
    out_dir: Path,
    *,
    workers: int = 1,
    checkpoint_path: Path | None = None,
    progress: bool | float = False,
    fresh: bool = False,
    on_mismatch: str = "refuse",
) -> dict[str, Any]:
    """Run the search for `config`, write the run folder, return the run record (run.json).

    `checkpoint_path` defaults to `<out_dir>.checkpoint.pkl` next to the run folder, so a
    workflow manager that deletes a failed job's outputs keeps it. An existing checkpoint
    is resumed (refused if it belongs to another config or package, or is not signed with
    this user's key; with ``on_mismatch="move"`` moved aside instead) unless `fresh`. Output
    and checkpoint paths and the machine's resources are checked and both locked
    (validate.py) before any compute. A finished run folder is refused unless `fresh` (or a
    checkpoint of its retrain is resumed): it then stays as it is, the live files going to a
    folder beside it, until the new one is published in its place (records.write_run_folder).
    `progress`: seconds between progress lines on stderr (True: every 10 s; a bar on a
    terminal); log.csv and progress.json are kept current either way (progress.py).
    SIGTERM/SIGINT at any moment stop the run with a checkpoint from which the same command
    (without `fresh`) completes it into the same files (`Interrupted`).
    """
    out_dir = Path(out_dir)
    check_out_name(out_dir)  # the default checkpoint is named after it
    ckpt = Path(checkpoint_path) if checkpoint_path else out_dir.with_name(out_dir.name + ".checkpoint.pkl")
    again = "run the same command again" + (" without --fresh" if fresh else "") + " to resume"
    with SignalFlag() as flag:  # a signal before the loop is acted on at the next check
        info = env_spec_info(config.env, config.env_kwargs, config.wrappers)  # before anything is written
        threshold = solve_threshold(config.env, config.solve_threshold)
        # running normalization lives in the weights (normalize.fold): the runners see raw observations
        check_resources(config, info["n_inputs"], info["n_outputs"], info["max_episode_steps"])
        check_run_paths(out_dir, ckpt, fresh=fresh)
        if ckpt.exists() and not fresh and on_mismatch == "refuse":
            checkpoint.check_checkpoint(ckpt, config)  # refused before anything is written (again under the lock)
        flag.check("before training started; nothing was written")
        lock = RunLock(out_dir, ckpt).acquire()
        try:
            remove_stale_parts(out_dir)
            evaluator = _evaluator(config, workers)
        except BaseException:
            lock.release()
            raise
        flag.on_signal = evaluator.control.stop
        try:
            flag.check("before training started; nothing was written")
            run = _Run(config, evaluator, flag, ckpt, again)
            return run.search_and_finish(out_dir, threshold, workers, fresh, on_mismatch, progress)
        finally:
            evaluator.close()
            lock.release()


@dataclass
class _Run:
    """One call of `train` once its checks passed and its folder is locked."""

    config: TrainConfig
    evaluator: Evaluator
    flag: SignalFlag
    ckpt: Path
    again: str  # how to resume, for the messages

    def search_and_finish(
        self, out_dir: Path, threshold: float, workers: int, fresh: bool, on_mismatch: str, progress: bool | float
    ) -> dict[str, Any]:
        """The loop from the checkpoint (or the start) to the budget's end, then `finish`."""
        config, ckpt = self.config, self.ckpt
        state, resumed_from = _start(config, self.evaluator, ckpt, fresh, on_mismatch)
        # a finished run stays whole until the new one replaces it: live files beside it
        live_dir = part_path(out_dir, "live") if (out_dir / "run.json").exists() else out_dir
        live = RunProgress(live_dir, config, state.log, every=progress_period(progress))
        with live:
            self.loop(state, threshold, live)
        try:  # the search is done: whatever stops the test or the write keeps it in a checkpoint
            record = finish(
                config, self.evaluator, state, out_dir, threshold, workers, resumed_from, self.flag.raise_if_set
            )
        except BaseException:
            with contextlib.suppress(Exception):
                save_checkpoint(ckpt, config, state)
            self.flag.check(
                f"during the final test episodes or write, after the search; checkpoint {ckpt}; {self.again}"
            )
            raise
        live.done()
        if live_dir != out_dir:
            safeio.remove_folder(live_dir)
        ckpt.unlink(missing_ok=True)
        return record

    def loop(self, state: State, threshold: float, live: RunProgress) -> None:
        """Generations until the budget is spent; checkpoints, and `Interrupted` on a signal."""
        config, flag = self.config, self.flag
        t0 = time.perf_counter()
        while _budget_left(config, state):
            try:
                row = _generation(config, self.evaluator, state, threshold, t0)
            except Aborted:  # a signal mid-generation: the state is as before it
                row = None
            if row is not None:
                state.log.append(row)
                live.update(row)  # log.csv row, progress line or bar, progress.json
            if flag.signum is not None or state.generation % config.checkpoint_every == 0:
                state.wall += time.perf_counter() - t0
                t0 = time.perf_counter()
                save_checkpoint(self.ckpt, config, state)
            if flag.signum is not None:
                raise Interrupted(
                    f"stopped by signal {flag.signum} after generation {state.generation}; "
                    f"checkpoint {self.ckpt}; {self.again}"
                )
        state.wall += time.perf_counter() - t0
