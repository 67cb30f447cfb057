"""What every simulator runner implements (`RUNNERS` in `tree_es.runners` names them).

A runner owns the environments of one process and runs rows in lockstep
(`lockstep.Lockstep`): `run_rows` takes rows from a `RowSource` (shared by the processes of
an `fitness.Evaluator`) until none are left and returns the rows it ran with their
results. The observation scaling and the spaces are fixed when the runner is built, so the
adapter between a model and the env is made here, once per leaf type.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from ..policy import Adapter
from .episodes import Control, Episodes, RowSource, Shaping


class Runner:
    """Base class: spaces, adapters and the row interface; subclasses step the envs."""

    obs_space: gym.Space
    act_space: gym.Space

    def __init__(self, env_id: str, env_kwargs: dict, nsteps: int = 0, obs_scaling: str = "none") -> None:
        self.env_id, self.env_kwargs = env_id, dict(env_kwargs)
        self.nsteps = nsteps
        self.obs_scaling = obs_scaling
        self.control: Control | None = None  # set by the evaluator that owns the runner
        self._adapters: dict[str, Adapter] = {}

    def adapter(self, leaf: str) -> Adapter:
        """The adapter for this env and leaf type."""
        if leaf not in self._adapters:
            self._adapters[leaf] = Adapter.for_spaces(
                self.env_id, self.obs_space, self.act_space, leaf, self.obs_scaling
            )
        return self._adapters[leaf]

    def run(
        self,
        layout: Any,
        weights: np.ndarray,
        seeds: np.ndarray,
        count: bool = False,
        collect: bool = False,
        shaping: Shaping | None = None,
    ) -> Episodes:
        """Run one episode per row: row k uses weights[k] and seed seeds[k]."""
        return self.run_rows(layout, weights, seeds, count, RowSource(len(seeds)), collect, shaping)[1]

    def run_rows(
        self,
        layout: Any,
        weights: np.ndarray,
        seeds: np.ndarray,
        count: bool,
        source: RowSource,
        collect: bool = False,
        shaping: Shaping | None = None,
    ) -> tuple[np.ndarray, Episodes]:
        """Run the rows `source` hands out; returns the rows run and the results of all rows
        (rows not run here are left at zero). `count` records node visits, `collect` sums
        each row's observations, `shaping` watches (and in training changes) walker episodes."""
        raise NotImplementedError

    def close(self) -> None:
        """Release the envs."""
