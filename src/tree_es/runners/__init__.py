"""Simulator runners: the environments that play a population's episodes in lockstep.

`RUNNERS` maps a `backend` name (the config field) to its runner class, given as
"module:Class" so that optional simulators are imported only when asked for (envpool is an
optional extra). Adding a simulator is one `base.Runner` subclass and one entry here.
"""

from __future__ import annotations

import importlib

from .base import Runner
from .episodes import Aborted, Control, EnvError, Episodes, RowSource, Shaping
from .lockstep import Lockstep

RUNNERS: dict[str, str] = {
    "gymnasium": "tree_es.runners.gym:GymRunner",
    "envpool": "tree_es.runners.envpool:EnvpoolRunner",
}


def runner_class(backend: str) -> type[Runner]:
    """The runner class of `backend`, imported on first use."""
    try:
        module, name = RUNNERS[backend].split(":")
    except KeyError:
        raise ValueError(f"unknown backend {backend!r}; known: {', '.join(RUNNERS)}") from None
    return getattr(importlib.import_module(module), name)


def make_runner(
    backend: str, env_id: str, env_kwargs: dict, nsteps: int = 0, obs_scaling: str = "none", wrappers: tuple = ()
) -> Runner:
    """The runner of `backend` for one env (`wrappers`: gymnasium observation wrappers, gymnasium only)."""
    if not wrappers:
        return runner_class(backend)(env_id, env_kwargs, nsteps, obs_scaling)
    if backend != "gymnasium":
        from ..config import ConfigError

        raise ConfigError(f"wrappers: only the gymnasium backend applies wrappers, not {backend}")
    return runner_class(backend)(env_id, env_kwargs, nsteps, obs_scaling, wrappers=tuple(wrappers))  # type: ignore[call-arg]  # gymnasium's runner takes them


__all__ = [
    "RUNNERS",
    "Aborted",
    "Control",
    "EnvError",
    "Episodes",
    "Lockstep",
    "RowSource",
    "Runner",
    "Shaping",
    "make_runner",
    "runner_class",
]
