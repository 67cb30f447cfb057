"""`backend: gymnasium`, the reference simulator: gymnasium envs stepped in lockstep."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..policy import make_env
from .base import Runner
from .episodes import EnvError, Episodes, RowSource, Shaping
from .lockstep import Lockstep, keep_rows


class GymRunner(Runner):
    """Gymnasium envs stepping many episodes in lockstep (one process).

    Envs are reused from episode to episode, except for envs that keep simulator state
    across `reset`: gymnasium's BipedalWalker keeps its Box2D world, so its episodes would
    depend on the episodes the env ran before (LunarLander builds a new world on reset).
    Those get a fresh env per episode, so an episode depends on its seed alone, whichever
    worker and env run it.
    """

    def __init__(
        self, env_id: str, env_kwargs: dict, nsteps: int = 0, obs_scaling: str = "none", wrappers: tuple = ()
    ) -> None:
        super().__init__(env_id, env_kwargs, nsteps, obs_scaling)
        self.wrappers = tuple(wrappers)  # observation wrappers (policy.make_env): models see their spaces
        probe = self._new_env()
        self.obs_space, self.act_space = probe.observation_space, probe.action_space
        self.fresh = _keeps_world(probe)
        self.envs: list[Any] = []  # idle envs, ready for a new episode
        self.release(probe)

    def _new_env(self) -> Any:
        return make_env(self.env_id, self.env_kwargs, wrappers=self.wrappers)

    def episode_env(self) -> Any:
        """An env for a new episode: an idle one, or a new one (always new if `fresh`)."""
        return self.envs.pop() if self.envs else self._new_env()

    def release(self, env: Any) -> None:
        """Hand back an env whose episode is over."""
        if self.fresh:
            env.close()
        else:
            self.envs.append(env)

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
        """Run the rows `source` hands out, keeping about `source.target` of them live; returns
        the rows run and the results (of all rows; rows not run here are left at zero).
        `collect` also sums each row's observations (for `normalize.RunningStats`)."""
        weights = np.atleast_2d(np.asarray(weights, dtype=np.float64))
        adapter = self.adapter(getattr(layout, "leaf", "linear"))
        loop = Lockstep(
            layout,
            weights,
            adapter,
            self.act_space.dtype,
            count,
            self.nsteps,
            collect=collect,
            control=self.control,
            shaping=shaping,
        )
        envs: list[Any] = []  # of the live rows, in live order
        steps: list[Any] = []

        def start(rows: np.ndarray) -> np.ndarray:
            first = []
            for k in rows.tolist():
                env = self.episode_env()
                envs.append(env)
                steps.append(env.step)
                first.append(env.reset(seed=int(seeds[k]))[0])
            loop.join(rows)
            return np.array(first, dtype=np.float64)

        try:
            obs = start(source.take(source.target))
            while steps:
                obs, rewards, ended = self._step(steps, loop.actions(obs), loop, seeds)
                keep = loop.end_step(obs, rewards, ended)
                if keep is None:
                    continue
                for i in np.flatnonzero(~keep).tolist():
                    self.release(envs[i])
                kept = np.flatnonzero(keep).tolist()
                envs[:] = [envs[i] for i in kept]
                steps[:] = [steps[i] for i in kept]
                (obs,) = keep_rows(keep, (obs,))
                more = source.take(source.target - len(steps))
                if more.size:
                    obs = np.concatenate([obs, start(more)])
        finally:
            for env in envs:  # only after an error: a finished run has no live envs
                self.release(env)
        return loop.taken(), loop.episodes()

    def _step(
        self, steps: list[Any], acts: Any, loop: Lockstep, seeds: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, list[int]]:
        """Step every live row's env with its action: the float64 observations and rewards, and
        the positions of the rows whose episode ended; an env that raises is an `EnvError`."""
        new_obs, rewards, ended = [], [], []
        j = 0
        try:
            for j, step in enumerate(steps):
                o, r, terminated, truncated, _ = step(acts[j])
                new_obs.append(o)
                rewards.append(r)
                if terminated or truncated:
                    ended.append(j)
        except Exception as err:  # noqa: BLE001 - re-raised with context
            k = int(loop.live[j])
            raise EnvError(
                f"{self.env_id}: step() raised {type(err).__name__}: {err} "
                f"(episode seed {int(seeds[k])}, step {int(loop.steps[j])})"
            ) from err
        return np.array(new_obs, dtype=np.float64), np.array(rewards, dtype=np.float64), ended

    def close(self) -> None:
        """Close every idle env."""
        for env in self.envs:
            env.close()
        self.envs = []


def _keeps_world(env: Any) -> bool:
    """Whether `env` keeps a Box2D world across resets (probed with one reset)."""
    world = getattr(env.unwrapped, "world", None)
    if world is None:
        return False
    env.reset(seed=0)
    return env.unwrapped.world is world
