"""The search's whole position (`State`): what a checkpoint holds and what `finish` reads.

Everything the loop needs to continue is a field here, CMA-ES's own state (`optimizer.CMA`)
and the restart schedule included, so that a run resumed from a pickle of it (checkpoint.py)
is bitwise the run that was not interrupted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .normalize import RunningStats, fold
from .optimizer import CMA, Restarts


@dataclass
class State:
    """Everything the loop needs to continue; pickled into checkpoints."""

    generation: int
    opt: CMA
    model: Any
    growth_rng: np.random.Generator
    schedule: Restarts
    restart_rng: np.random.Generator
    restarts: int = 0
    inc_stall: int = 0  # generations since the incumbent improved or CMA-ES (re)started
    growths: int = 0
    incumbent: dict | None = None  # {"model": dict, "val": float, "generation": int}
    current_best: tuple | None = None  # (weights, val) of the current shape
    ref_score: float = -math.inf
    stall: int = 0
    best_so_far: float = -math.inf
    env_steps: int = 0
    val_env_steps: int = 0
    evaluations: int = 0
    wall: float = 0.0
    nonfinite: int = 0
    solved_steps: int | None = None
    solved_wall: float | None = None
    solved_generation: int | None = None
    confidently_solved: bool = False  # validation mean - 1 SE >= threshold
    stop_reason: str | None = None
    log: list = field(default_factory=list)
    obs_stats: RunningStats | None = None  # obs_scaling running: what the weights are read against

    def raw(self, weights: np.ndarray) -> np.ndarray:
        """`weights` (CMA-ES's, one row per candidate) in raw observation units: the running
        normalization folded in, so that the runners and the saved model see raw observations."""
        if self.obs_stats is None:
            return weights
        return fold(self.model.layout(), weights, self.obs_stats.mean, self.obs_stats.std)
