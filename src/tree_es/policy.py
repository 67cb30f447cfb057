"""The policy adapter between a model and a Gymnasium environment's spaces (thesis 2.1, 2.2).

With `scaling="bounds"`, observations are scaled by the space's finite bounds to [-1, 1];
unbounded dimensions, and absurdly wide ones (e.g. float32-max velocity bounds), are passed
through unchanged. With `scaling="none"` (the default) raw observations are used: declared
bounds are often far wider than the visited range (LunarLander's velocity bounds are +-10,
visited values mostly within +-2), and scaling by them shrinks the informative features an
order of magnitude below the bias, which CMA-ES, starting isotropic, is slow to undo
(measured in docs/decisions.md). A
model's output becomes an action by argmax for `Discrete` spaces, and for `Box` spaces by
clipping into the bounds (constant and linear leaves) or by rescaling from (0, 1)
(perceptron leaves). Any env with a `Box` observation space and a `Discrete` or `Box`
action space works; others get a `SpaceError` (Dict or Tuple observations work through the
`wrappers` setting, e.g. FlattenObservation, which `make_env` applies). Env ids may be
``module:Env-v0`` (the module is imported first, registering the env), as in `gymnasium.make`,
but only a module the user allowed (`allow_import`: ``--allow-import`` on the command line,
``allow_import`` in the workflow config): an env id read from a model file, a run folder or a
table never imports code by itself.
"""

from __future__ import annotations

import difflib
import importlib
import inspect
import json
import math
import os
import re
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.envs.registration import load_env_creator

from .config import ConfigError

SCALINGS = ("none", "bounds")
#: bounds wider than this are treated as unbounded (no scaling)
MAX_SCALED_WIDTH = 1e4

FEATURE_NAMES: dict[str, list[str]] = {
    "LunarLander": ["x", "y", "vx", "vy", "angle", "angular_velocity", "left_leg", "right_leg"],
    "CartPole": ["cart_position", "cart_velocity", "pole_angle", "pole_angular_velocity"],
    "Pendulum": ["cos_theta", "sin_theta", "angular_velocity"],
    "Acrobot": ["cos_theta1", "sin_theta1", "cos_theta2", "sin_theta2", "omega1", "omega2"],
    "MountainCar": ["position", "velocity"],
    "MountainCarContinuous": ["position", "velocity"],
    "BipedalWalker": [
        "hull_angle",
        "hull_angular_velocity",
        "vx",
        "vy",
        "hip1_angle",
        "hip1_speed",
        "knee1_angle",
        "knee1_speed",
        "leg1_contact",
        "hip2_angle",
        "hip2_speed",
        "knee2_angle",
        "knee2_speed",
        "leg2_contact",
    ]
    + [f"lidar{i}" for i in range(10)],
}
FEATURE_NAMES["BipedalWalkerHardcore"] = FEATURE_NAMES["BipedalWalker"]
FEATURE_NAMES["LunarLanderContinuous"] = FEATURE_NAMES["LunarLander"]

ACTION_NAMES: dict[str, list[str]] = {
    "LunarLander": ["noop", "fire_left", "fire_main", "fire_right"],
    "LunarLanderContinuous": ["main_throttle", "lateral_throttle"],
    "CartPole": ["push_left", "push_right"],
    "Pendulum": ["torque"],
    "Acrobot": ["torque_-1", "torque_0", "torque_+1"],
    "MountainCar": ["push_left", "no_push", "push_right"],
    "MountainCarContinuous": ["force"],
    "BipedalWalker": ["hip1", "knee1", "hip2", "knee2"],
    "BipedalWalkerHardcore": ["hip1", "knee1", "hip2", "knee2"],
}


class SpaceError(ConfigError):
    """The environment's spaces are of a kind the adapter cannot map."""


def env_family(env_id: str) -> str:
    """The name shared by an env's versions and namespaces: module:ns/LunarLander-v3 -> LunarLander."""
    return env_id.split(":")[-1].split("/")[-1].split("-v")[0]


def feature_names(env_id: str, n: int) -> list[str]:
    """Readable names of the observation features (x0, x1, ... when unknown)."""
    names = FEATURE_NAMES.get(env_family(env_id))
    return list(names) if names and len(names) == n else [f"x{i}" for i in range(n)]


def action_names(env_id: str, n: int) -> list[str]:
    """Readable names of the actions or action dimensions (a0, a1, ... when unknown)."""
    names = ACTION_NAMES.get(env_family(env_id))
    return list(names) if names and len(names) == n else [f"a{i}" for i in range(n)]


# ---- which modules an env id may import ----------------------------------------------------
#: the environment variable holding the allowed modules (comma-separated), so that the
#: processes a run starts (workers, the pipeline's jobs) allow the same ones
ALLOW_ENV = "TREE_ES_ALLOW_IMPORT"
_MODULE = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*")


def env_module(env_id: str) -> str:
    """The module a ``module:Env-v0`` id names ('' for a registered id)."""
    return env_id.rpartition(":")[0] if isinstance(env_id, str) else ""


def allowed_modules() -> frozenset[str]:
    """The modules ``module:Env-v0`` ids may import in this process."""
    return frozenset(m for m in os.environ.get(ALLOW_ENV, "").split(",") if m)


def _checked(modules: Iterable[str]) -> list[str]:
    modules = list(modules)
    bad = [m for m in modules if not isinstance(m, str) or not _MODULE.fullmatch(m)]
    if bad:
        raise ConfigError(f"allow_import: {bad[0]!r} is not a module name such as mypackage.envs")
    return modules


def allow_import(modules: Iterable[str]) -> None:
    """Let ``module:Env-v0`` ids import `modules`, in this process and the ones it starts."""
    os.environ[ALLOW_ENV] = ",".join(sorted(allowed_modules() | set(_checked(modules))))


@contextmanager
def allowing(modules: Iterable[str]) -> Iterator[None]:
    """`allow_import` for the duration of a `with` block."""
    before = os.environ.get(ALLOW_ENV)
    allow_import(modules)
    try:
        yield
    finally:
        if before is None:
            os.environ.pop(ALLOW_ENV, None)
        else:
            os.environ[ALLOW_ENV] = before


def import_refusal(env_id: str, how: str = "pass --allow-import {module}") -> str:
    """Why `env_id` may not import its module here ('' if it may): `how` says how to allow it."""
    module = env_module(env_id)
    if not module or module in allowed_modules():
        return ""
    return (
        f"{env_id!r} names module {module!r}, and tree-es imports a module named by a file only when "
        f"allowed; {how.format(module=module)} if you trust it"
    )


def check_env_id(env_id: str) -> gym.envs.registration.EnvSpec:
    """The registered spec of `env_id`, or a ConfigError suggesting close registered ids.

    ``module:Env-v0`` (as `gymnasium.make` accepts it) imports `module` first, which
    registers the env, if the module is allowed (`allow_import`); the spec of ``Env-v0`` is
    returned. A module that raises, or calls sys.exit, while it is imported is an error.
    """
    if not isinstance(env_id, str) or not env_id.strip():
        raise ConfigError(f"env: expected a Gymnasium id such as 'CartPole-v1', got {env_id!r}")
    module, _, name = env_id.rpartition(":")
    if module:
        refusal = import_refusal(env_id, "pass --allow-import {module} (the pipeline: allow_import in its config)")
        if refusal:
            raise ConfigError(f"env: {refusal}")
        try:
            importlib.import_module(module)
        except (Exception, SystemExit) as err:  # noqa: BLE001 - any failure to import is the user's module
            raise ConfigError(
                f"env: cannot import module {module!r} of {env_id!r} ({type(err).__name__}: {_first_line(err)}); "
                "is it installed or on PYTHONPATH?"
            ) from None
    try:
        return gym.spec(name)
    except gym.error.Error as err:
        close = difflib.get_close_matches(name, list(gym.registry), n=3)
        hint = f"; did you mean {', '.join(close)}?" if close else ""
        where = f" after importing {module!r}" if module else ""
        raise ConfigError(
            f"env: {env_id!r} is not a registered Gymnasium id{where} ({type(err).__name__}){hint}"
        ) from None


def check_env_kwargs(env_id: str, env_kwargs: dict) -> None:
    """Check keyword arguments against the env's constructor: names, and the type of each
    default (a bool stays a bool: ``{"hardcore": "false"}`` is refused)."""
    spec = check_env_id(env_id)
    if not isinstance(env_kwargs, dict):
        raise ConfigError(f"env_kwargs: expected a JSON object, got {env_kwargs!r}")
    try:
        creator = spec.entry_point if callable(spec.entry_point) else load_env_creator(str(spec.entry_point))
        params = inspect.signature(creator).parameters
    except Exception:  # noqa: BLE001 - no signature to check against; gymnasium.make will tell
        return
    open_ended = any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values())
    accepted = {
        k: p
        for k, p in params.items()
        if p.kind in (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY) and k != "render_mode"
    }
    defaults = {**{k: p.default for k, p in accepted.items()}, **dict(spec.kwargs or {})}
    for key, value in env_kwargs.items():
        if key == "render_mode":
            raise ConfigError("env_kwargs: render_mode is set by tree-es, not by env_kwargs")
        if key not in accepted and not open_ended:
            names = ", ".join(accepted) or "none"
            raise ConfigError(f"env_kwargs: {env_id} does not accept {key!r} (its keyword arguments: {names})")
        default = defaults.get(key, inspect.Parameter.empty)
        expected = _kwarg_type(default)
        if expected is not None and not _has_type(value, expected):
            raise ConfigError(
                f"env_kwargs: {key}={json.dumps(value)} for {env_id} must be {expected} like its default "
                f"{json.dumps(default)}"
            )


def _kwarg_type(default: Any) -> str | None:
    if isinstance(default, bool):
        return "true or false"
    if isinstance(default, int):
        return "an integer"
    if isinstance(default, float):
        return "a number"
    if isinstance(default, str):
        return "text"
    return None


def _has_type(value: Any, expected: str) -> bool:
    if expected == "true or false":
        return isinstance(value, bool)
    if expected == "an integer":
        return isinstance(value, int) and not isinstance(value, bool)
    if expected == "a number":
        return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    return isinstance(value, str)


def _first_line(err: BaseException) -> str:
    text = str(err).strip().splitlines()
    return text[0][:200] if text else ""


def make_env(
    env_id: str, env_kwargs: dict | None = None, render_mode: str | None = None, wrappers: Sequence[str] = ()
) -> gym.Env:
    """`gymnasium.make(env_id, **env_kwargs)`, then `wrappers` (names in gymnasium.wrappers)
    in order; every failure becomes a ConfigError naming the env and the cause."""
    check_env_kwargs(env_id, dict(env_kwargs or {}))
    kwargs = dict(env_kwargs or {})
    if render_mode is not None:
        kwargs["render_mode"] = render_mode
    try:
        env = gym.make(env_id, **kwargs)
    except TypeError as err:
        raise ConfigError(f"env_kwargs: {env_id} does not accept {env_kwargs!r} ({_first_line(err)})") from None
    except gym.error.DependencyNotInstalled as err:
        raise ConfigError(f"env: {env_id} needs an extra dependency: {_first_line(err)}") from None
    except Exception as err:  # noqa: BLE001 - the env's own checks (e.g. an AssertionError on a kwarg)
        what = f" with env_kwargs {json.dumps(env_kwargs)}" if env_kwargs else ""
        column = "env_kwargs" if env_kwargs else "env"
        raise ConfigError(
            f"{column}: making {env_id}{what} failed ({type(err).__name__}: {_first_line(err) or 'no message'})"
        ) from None
    for name in wrappers:
        wrapper = getattr(gym.wrappers, name, None)
        if wrapper is None:
            env.close()
            raise ConfigError(f"wrappers: gymnasium.wrappers has no {name!r}")
        try:
            env = wrapper(env)
        except Exception as err:  # noqa: BLE001 - e.g. an image wrapper on a vector observation
            env.close()
            raise ConfigError(
                f"wrappers: {name} cannot wrap {env_id}'s observations ({type(err).__name__}: {_first_line(err)})"
            ) from None
    return env


@dataclass(frozen=True)
class Adapter:
    """Maps raw observations to model inputs and model outputs to actions, batched over rows."""

    env_id: str
    n_inputs: int
    n_outputs: int
    discrete: bool
    obs_mid: np.ndarray
    obs_half: np.ndarray
    obs_scaled: np.ndarray  # bool mask of the dimensions that are scaled
    act_low: np.ndarray | None
    act_high: np.ndarray | None
    rescale: bool  # perceptron leaves on a Box: map (0, 1) onto [low, high]

    @classmethod
    def for_spaces(
        cls, env_id: str, obs_space: gym.Space, act_space: gym.Space, leaf: str = "linear", scaling: str = "none"
    ) -> Adapter:
        """Build the adapter for an env's spaces; raises SpaceError for unsupported spaces."""
        if scaling not in SCALINGS:
            raise ConfigError(f"obs_scaling: {scaling!r} is not one of {', '.join(SCALINGS)}")
        if not isinstance(obs_space, gym.spaces.Box) or len(obs_space.shape) != 1:
            raise SpaceError(
                f"{env_id}: observation space {obs_space} is not supported; tree-es needs a 1-D Box"
                + (
                    ""
                    if isinstance(obs_space, gym.spaces.Box) and len(obs_space.shape) == 1
                    else " (for Dict or Tuple observations set wrappers to FlattenObservation)"
                )
            )
        low = obs_space.low.astype(np.float64)
        high = obs_space.high.astype(np.float64)
        with np.errstate(invalid="ignore", over="ignore"):
            width = high - low
        scaled = np.isfinite(low) & np.isfinite(high) & (width > 0) & (width <= MAX_SCALED_WIDTH)
        if scaling == "none":
            scaled = np.zeros_like(scaled)
        with np.errstate(invalid="ignore", over="ignore"):
            mid = np.where(scaled, (low + high) / 2, 0.0)
            half = np.where(scaled, width / 2, 1.0)
        if isinstance(act_space, gym.spaces.Discrete):
            return cls(env_id, obs_space.shape[0], int(act_space.n), True, mid, half, scaled, None, None, False)
        if isinstance(act_space, gym.spaces.Box) and len(act_space.shape) == 1:
            alow = act_space.low.astype(np.float64)
            ahigh = act_space.high.astype(np.float64)
            if not (np.isfinite(alow).all() and np.isfinite(ahigh).all()):
                raise SpaceError(f"{env_id}: action space {act_space} has infinite bounds")
            return cls(
                env_id,
                obs_space.shape[0],
                act_space.shape[0],
                False,
                mid,
                half,
                scaled,
                alow,
                ahigh,
                leaf == "perceptron",
            )
        raise SpaceError(f"{env_id}: action space {act_space} is not supported; tree-es needs Discrete or a 1-D Box")

    @classmethod
    def for_env(cls, env: gym.Env, env_id: str, leaf: str = "linear", scaling: str = "none") -> Adapter:
        """The adapter for an existing env."""
        return cls.for_spaces(env_id, env.observation_space, env.action_space, leaf, scaling)

    def inputs(self, obs: np.ndarray) -> np.ndarray:
        """Raw observations (..., n_inputs) to model inputs (scaled where bounded)."""
        obs = np.asarray(obs, dtype=np.float64)
        return np.where(self.obs_scaled, (obs - self.obs_mid) / self.obs_half, obs)

    def actions(self, out: np.ndarray) -> np.ndarray:
        """Model outputs (P, n_outputs) to actions: argmax for Discrete, clip/rescale for Box."""
        if self.discrete:
            return np.argmax(out, axis=-1)
        if self.rescale:
            assert self.act_low is not None and self.act_high is not None  # rescale needs bounds
            return self.act_low + out * (self.act_high - self.act_low)
        return np.clip(out, self.act_low, self.act_high)

    @property
    def feature_names(self) -> list[str]:
        """Names of the observation features."""
        return feature_names(self.env_id, self.n_inputs)

    @property
    def action_names(self) -> list[str]:
        """Names of the actions (Discrete) or action dimensions (Box)."""
        return action_names(self.env_id, self.n_outputs)


def env_spec_info(env_id: str, env_kwargs: dict | None = None, wrappers: Sequence[str] = ()) -> dict[str, Any]:
    """What the pipeline needs to know of an env before any job: threshold, steps, spaces.

    Builds the env once (cheap for the supported tasks) to read its spaces; raises
    ConfigError for unknown ids, bad kwargs and unsupported spaces.
    """
    spec = check_env_id(env_id)
    env = make_env(env_id, env_kwargs, wrappers=wrappers)
    try:
        adapter = Adapter.for_env(env, env_id)
    finally:
        env.close()
    threshold = spec.reward_threshold
    return {
        "env": env_id,
        "reward_threshold": None if threshold is None else float(threshold),
        "max_episode_steps": spec.max_episode_steps,
        "n_inputs": adapter.n_inputs,
        "n_outputs": adapter.n_outputs,
        "discrete": adapter.discrete,
    }


def solve_threshold(env_id: str, configured: float) -> float:
    """The configured threshold, else the spec's reward_threshold, else nan."""
    if not math.isnan(configured):
        return float(configured)
    threshold = check_env_id(env_id).reward_threshold
    return math.nan if threshold is None else float(threshold)
