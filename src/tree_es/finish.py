"""The end of a run (thesis 2.1: the score a run reports): the incumbent's held-out test
episodes on gymnasium, the reference simulator, whatever backend trained it; the check
that pruning the nodes those episodes never visit changes none of their returns; and the
run folder (`log.csv`, `tree.json`, `eval.csv`, `run.json` with their digests), written at
once by `records.write_run_folder`.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from . import blas
from .config import COURSE, WALK_SHARE, TrainConfig
from .fitness import Evaluator, episode_seeds, shaping
from .modelfile import model_record
from .models import model_from_dict
from .policy import env_spec_info
from .provenance import git_commit, machine, versions
from .records import LOG_COLUMNS, csv_text, json_text, write_run_folder
from .tree import prune_unvisited

if TYPE_CHECKING:
    from collections.abc import Callable
    from pathlib import Path

    from .state import State


def scaling_of(config: TrainConfig) -> str:
    """The observation scaling a saved model needs: running normalization is folded into its weights."""
    return "none" if config.obs_scaling == "running" else config.obs_scaling


def finish(
    config: TrainConfig,
    evaluator: Evaluator,
    state: State,
    out_dir: Path,
    threshold: float,
    workers: int,
    resumed_from: int | None,
    before_publish: Callable[[], None] | None = None,
) -> dict[str, Any]:
    """Test the incumbent on gymnasium (the reference simulator, whatever trained it), prune
    unvisited nodes, write the run folder (`before_publish`: see records.write_run_folder)."""
    if evaluator.backend == "gymnasium":
        return _write_run(
            config, evaluator, evaluator, state, out_dir, threshold, workers, resumed_from, before_publish
        )
    with Evaluator(
        config.env,
        config.env_kwargs,
        config.nsteps,
        "gymnasium",
        workers,
        obs_scaling=scaling_of(config),
        wrappers=config.wrappers,
    ) as reference:
        return _write_run(
            config, evaluator, reference, state, out_dir, threshold, workers, resumed_from, before_publish
        )


def _write_run(
    config: TrainConfig,
    evaluator: Evaluator,
    tester: Evaluator,
    state: State,
    out_dir: Path,
    threshold: float,
    workers: int,
    resumed_from: int | None,
    before_publish: Callable[[], None] | None = None,
) -> dict[str, Any]:
    """The test episodes on `tester`, the pruning check, and the run folder's files."""
    assert state.incumbent is not None  # the first generation validates
    model = model_from_dict(state.incumbent["model"])
    seeds = episode_seeds(config.seed, "test", 0, config.test_episodes)
    is_tree = hasattr(model, "tree")
    ep = tester.episodes(
        model.layout(), model.get_weights()[None, :], seeds, count=is_tree, shaping=shaping(config, training=False)
    )
    returns, lengths = ep.returns[0], ep.lengths[0]
    adapter = evaluator.adapter(config.leaf)
    visits = [int(c) for c in ep.counts[0]] if is_tree and ep.counts is not None else None
    n_pruned, pruned_same = model.n_nodes, True
    if visits is not None:
        pruned = prune_unvisited(model.tree, visits)  # type: ignore[union-attr]  # visits: trees only
        n_pruned = pruned.n_nodes
        if n_pruned < model.n_nodes:
            from .compiled import TreeLayout

            check = tester.episodes(TreeLayout.of(pruned), pruned.get_weights()[None, :], seeds)
            pruned_same = bool(np.array_equal(check.returns[0], returns) and np.array_equal(check.lengths[0], lengths))
    files = {
        "eval.csv": csv_text(
            ["episode", "seed", "return", "length"],
            [
                {"episode": i, "seed": int(s), "return": float(r), "length": int(n)}
                for i, (s, r, n) in enumerate(zip(seeds, returns, lengths))
            ],
        ),
        "log.csv": csv_text(LOG_COLUMNS, state.log),
        "tree.json": json_text(
            model_record(model, config.env, config.env_kwargs, adapter, visits, scaling_of(config), config.wrappers)
        ),
    }
    backends = (evaluator.backend, tester.backend)
    record = _record(config, state, threshold, workers, resumed_from, backends, model, (n_pruned, pruned_same), ep)
    return write_run_folder(out_dir, files, record, before_publish)  # all four at once, run.json with their digests


def _record(
    config: TrainConfig,
    state: State,
    threshold: float,
    workers: int,
    resumed_from: int | None,
    backends: tuple[str, str],
    model: Any,
    pruning: tuple[int, bool],
    ep: Any,
) -> dict[str, Any]:
    """run.json: the config, seeds, versions and machine, the budget spent and the test results
    (`ep`: the test episodes; `backends`: (training, test); `pruning`: (nodes kept, same returns))."""
    assert state.incumbent is not None
    returns, lengths = ep.returns[0], ep.lengths[0]
    test_mean = float(np.mean(returns))
    return {
        "config": config.to_dict(),
        "seed": config.seed,
        "label": config.label,
        "versions": versions(),
        "machine": machine(),
        "blas": blas.info(),
        "git_commit": git_commit(),
        "workers": workers,
        "train_backend": backends[0],
        "test_backend": backends[1],
        "resumed_from_generation": resumed_from,
        "generations": state.generation,
        "evaluations": state.evaluations,
        "env_steps": state.env_steps,
        "val_env_steps": state.val_env_steps,
        "test_env_steps": int(lengths.sum()),
        "wall_s": round(state.wall, 3),
        "test_mean": test_mean,
        "test_std": float(np.std(returns)),
        "test_median": float(np.median(returns)),
        "test_min": float(np.min(returns)),
        "test_max": float(np.max(returns)),
        "test_nonfinite": int(ep.nonfinite.sum()),
        "incumbent_val": state.incumbent["val"],
        "incumbent_generation": state.incumbent["generation"],
        "solve_threshold": threshold,
        "solved": bool(not math.isnan(threshold) and test_mean >= threshold),
        "steps_to_solve": state.solved_steps,
        "wall_to_solve": None if state.solved_wall is None else round(state.solved_wall, 3),
        "generation_solved": state.solved_generation,
        "n_nodes": model.n_nodes,
        "n_nodes_pruned": pruning[0],
        "pruned_returns_identical": pruning[1],
        "depth": model.depth,
        "n_weights": model.n_weights,
        "growths": state.growths,
        "restarts": state.restarts,
        "nonfinite": state.nonfinite,
        "stop_reason": state.stop_reason,
        **(walker_outcomes(ep, episode_limit(config)) if ep.distance is not None else {}),
    }


def episode_limit(config: TrainConfig) -> int:
    """The step at which the run's episodes are cut: nsteps, or the env's own time limit."""
    own = env_spec_info(config.env, config.env_kwargs, config.wrappers)["max_episode_steps"] or 0
    return min(config.nsteps, own) if config.nsteps and own else (config.nsteps or own)


def walker_outcomes(ep: Any, limit: int) -> dict[str, Any]:
    """What a walker's test episodes did: each falls (a fall's reward), finishes (ends before
    the step limit without a fall: the end of the course), walks (reaches the step limit
    after at least `WALK_SHARE` of the course) or stands (the rest); and the distance walked,
    as a share of the course. Empty for envs whose episodes are not watched."""
    if ep.distance is None or ep.fell is None:
        return {}
    share = ep.distance[0] / COURSE
    fell, lengths = ep.fell[0], ep.lengths[0]
    timed_out = ~fell & (lengths >= limit)
    outcomes = {
        "fall": int(fell.sum()),
        "finish": int((~fell & ~timed_out).sum()),
        "walk": int((timed_out & (share >= WALK_SHARE)).sum()),
        "stand": int((timed_out & (share < WALK_SHARE)).sum()),
    }
    return {
        "test_outcomes": outcomes,
        "test_distance_mean": float(np.mean(share)),
        "test_distance_min": float(np.min(share)),
        "test_distance_max": float(np.max(share)),
    }
