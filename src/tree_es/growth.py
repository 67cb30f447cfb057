"""Architecture search (thesis 2.3.3): when the search stagnates, grow the tree and restart CMA-ES.

Growth (`Tree.add_node`, Algorithm 3) is function-preserving, so the grown model starts
from its shape's best validated weights with the same score, and CMA-ES restarts there:
cold (`sigma0` or `growth_sigma`, a fresh covariance), with its step size kept (`sigma`),
or warm (the old distribution, the new weights' rows copied from the weights they copy,
`optimizer.grown_covariance`). A model that cannot grow restarts CMA-ES at the same point
with the population and step size of the restart schedule (`optimizer.Restarts`).

Every random draw of a run comes from one stream per purpose (`stream`), derived from the
run seed, so growth and restarts never shift another purpose's numbers.
"""

from __future__ import annotations

import math

import numpy as np

from .config import TrainConfig
from .fitness import Evaluator, episode_seeds, run_to_end
from .optimizer import CMA, grown_covariance
from .state import State

__all__ = ["grow_or_restart", "start_cma", "stream"]

_PURPOSES = {"init": 1, "growth": 2, "cma": 3, "restart": 4}


def stream(config: TrainConfig, name: str, index: int = 0) -> np.random.Generator:
    """An independent generator for one purpose of the run (init, growth, cma, restart), from the run seed."""
    return np.random.default_rng(np.random.SeedSequence([config.seed, _PURPOSES[name], index]))


def start_cma(
    config: TrainConfig, x0: np.ndarray, sigma: float, start: int, popsize: int, covariance: np.ndarray | None = None
) -> CMA:
    """CMA-ES's start number `start` of the run (its sampler's own stream)."""
    return CMA(x0, sigma, popsize, stream(config, "cma", start), config.optimizer_settings(), covariance)


def _most_visited_leaf(config: TrainConfig, evaluator: Evaluator, state: State, weights: np.ndarray) -> int:
    """growth "visits": the leaf the validation episodes reach most often (the lowest index on ties)."""
    seeds = episode_seeds(config.seed, "validation", 0, config.val_episodes)
    ep = run_to_end(evaluator, state.model.layout(), state.raw(weights[None, :]), seeds, count=True)
    state.val_env_steps += int(ep.lengths.sum())
    assert ep.counts is not None  # count=True
    counts = ep.counts[0]
    leaves = [i for i, left in enumerate(state.model.layout().left) if left < 0]
    return max(leaves, key=lambda i: (counts[i], -i))


def grow_or_restart(config: TrainConfig, evaluator: Evaluator, state: State) -> bool:
    """Grow the tree from its shape's best weights and restart CMA-ES, or just restart (with
    the population and step size of the restart schedule); True if it grew."""
    weights = state.current_best[0] if state.current_best is not None else state.opt.mean
    grew = False
    warm_cov = None
    if config.grows and state.model.can_grow(config.max_nodes):
        state.model.set_weights(weights)
        leaf_index = _most_visited_leaf(config, evaluator, state, weights) if config.growth == "visits" else None
        source, group = state.model.grow(state.growth_rng, leaf_index=leaf_index, init_scale=config.init_scale)
        if config.growth_restart == "warm":
            warm_cov = grown_covariance(state.opt.distribution(), source, group)
        weights = state.model.get_weights()
        if state.current_best is not None:  # growth keeps the function, hence the score
            state.current_best = (weights.copy(), state.current_best[1])
        state.growths += 1
        grew = True
    state.restarts += 1
    settings = config.optimizer_settings()
    if grew:
        popsize = state.schedule.population(settings, len(weights))
        if warm_cov is not None:
            # sigma^2 C with sigma = 1 is the old distribution; CMA-ES then adapts both as usual
            sigma = float(np.sqrt(np.mean(np.diag(warm_cov))))
            state.opt = start_cma(config, weights, sigma, state.restarts, popsize, warm_cov / sigma**2)
        else:
            if config.growth_restart == "sigma":
                sigma = state.opt.sigma
            else:
                sigma = config.growth_sigma if config.growth_sigma > 0 else config.sigma0
            state.opt = start_cma(config, weights, sigma, state.restarts, popsize)
    else:
        popsize, sigma = state.schedule.next(settings, len(weights), config.sigma0, state.restart_rng)
        state.opt = start_cma(config, weights, sigma, state.restarts, popsize)
    state.ref_score = -math.inf
    state.stall = 0
    state.inc_stall = 0
    return grew
