"""`backend: envpool`: a population's episodes stepped in one batched C++ env (optional extra).

`EnvpoolRunner` implements `base.Runner` with the same lockstep loop
(`lockstep.Lockstep`): every (individual, episode) row a process takes from its
`RowSource` is one env of an `envpool` pool (num_envs = rows taken at once),
and each step sends the live rows' actions in one call (`step(actions, env_id=live)`), so
finished rows are never stepped again and envpool's auto-reset never starts a second
episode. Install it with ``pip install -e '.[fast]'``.

Seeding. envpool fixes each env's seed when the pool is created (`reset(seed=...)` is
ignored); since 1.2.5 (PR #349) it takes one seed per env, so env k of the pool gets row
k's episode seed (older versions seed env k with seed + k: refused with a ConfigError).
What that reproduces, and what it cannot:

* an episode is a function of its seed alone: rows with equal seeds (every individual on
  a generation's seeds) see the same episode, whatever the rows around them, the order,
  the number of rows or workers; a run is deterministic for its run seed;
* seeds are taken modulo 2**32 and passed as int32 (two's complement), which is one to one
  on the seeds `fitness.episode_seeds` makes;
* but seed s on envpool is *not* gymnasium's episode for seed s: envpool's C++ ports draw
  their initial states and terrain from their own generator (std::mt19937), not numpy's,
  so the two backends run different episodes for the same seed, and their dynamics are
  ports, not copies (rewards also come as float32). Compare return distributions, never
  single episodes (docs/speed.md: the agreement check); thesis numbers use gymnasium.

The adapter is built from *gymnasium's* spaces for the id: envpool's Box2D observation
spaces carry placeholder bounds (about 1e-38 to 3e38) that would switch observation scaling
off and change what a trained tree sees.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any

import numpy as np

from ..config import ConfigError
from ..policy import make_env
from .base import Runner
from .episodes import Episodes, RowSource, Shaping
from .lockstep import Lockstep, keep_rows

#: (gymnasium id, env_kwargs) -> envpool id, for the tasks whose twins we checked (spaces,
#: time limits); env_kwargs are given as sorted (key, value) tuples
TWINS: dict[tuple[str, tuple], str] = {
    ("CartPole-v1", ()): "CartPole-v1",
    ("Acrobot-v1", ()): "Acrobot-v1",
    ("MountainCar-v0", ()): "MountainCar-v0",
    ("MountainCarContinuous-v0", ()): "MountainCarContinuous-v0",
    ("Pendulum-v1", ()): "Pendulum-v1",
    ("LunarLander-v3", ()): "LunarLander-v3",
    ("LunarLander-v3", (("continuous", False),)): "LunarLander-v3",
    ("LunarLander-v3", (("continuous", True),)): "LunarLanderContinuous-v3",
    ("LunarLanderContinuous-v3", ()): "LunarLanderContinuous-v3",
    ("BipedalWalker-v3", ()): "BipedalWalker-v3",
    ("BipedalWalker-v3", (("hardcore", False),)): "BipedalWalker-v3",
    ("BipedalWalker-v3", (("hardcore", True),)): "BipedalWalkerHardcore-v3",
    ("BipedalWalkerHardcore-v3", ()): "BipedalWalkerHardcore-v3",
}


def _import_envpool() -> Any:
    try:
        import envpool
    except ImportError:
        raise ConfigError("envpool is not installed: pip install -e '.[fast]'") from None
    return envpool


def envpool_id(env_id: str, env_kwargs: dict) -> str:
    """The envpool id of a gymnasium id with its kwargs; ConfigError naming the twins otherwise."""
    envpool = _import_envpool()
    available = set(envpool.list_all_envs())
    key = (env_id, tuple(sorted((env_kwargs or {}).items())))
    twin = TWINS.get(key)
    if twin is None or twin not in available:
        ids = sorted({gid for (gid, _), eid in TWINS.items() if eid in available})
        variants = sorted(f"{gid} {dict(kw)}" for (gid, kw), eid in TWINS.items() if kw and eid in available)
        what = f"{env_id} with env_kwargs {env_kwargs}" if env_kwargs else env_id
        raise ConfigError(
            f"backend envpool: {what} has no envpool twin; envpool runs {', '.join(ids)} "
            f"(and {', '.join(variants)}); use backend gymnasium for the others"
        )
    return twin


def envpool_seeds(seeds: np.ndarray) -> list[int]:
    """Episode seeds as envpool's int32 seeds: modulo 2**32, then two's complement (one to one)."""
    s = np.asarray(seeds, dtype=np.int64) % (1 << 32)
    return np.where(s >= 1 << 31, s - (1 << 32), s).astype(np.int64).tolist()


class EnvpoolRunner(Runner):
    """envpool pools stepping the rows of a call in lockstep (one process)."""

    def __init__(
        self, env_id: str, env_kwargs: dict, nsteps: int = 0, obs_scaling: str = "none", num_threads: int = 0
    ) -> None:
        super().__init__(env_id, env_kwargs, nsteps, obs_scaling)
        self.envpool = _import_envpool()
        self.pool_id = envpool_id(env_id, self.env_kwargs)
        self.num_threads = num_threads  # 0: envpool's default, one thread per core
        probe = make_env(env_id, self.env_kwargs)  # gymnasium's spaces: see the module docstring
        self.obs_space, self.act_space = probe.observation_space, probe.action_space
        probe.close()
        with warnings.catch_warnings():  # envpool's placeholder Box2D bounds warn on float32 casts
            warnings.simplefilter("ignore")
            pool_obs = self.envpool.make_spec(self.pool_id).gymnasium_observation_space
        if pool_obs.shape != self.obs_space.shape:
            raise ConfigError(
                f"backend envpool: {self.pool_id} observes {pool_obs.shape}, gymnasium's {env_id} {self.obs_space.shape}"
            )
        try:  # per-env seeds came with envpool's PR #349 (in 1.2.5; older versions add the env index)
            self.make_pool(np.zeros(1, dtype=np.int64))
        except (AssertionError, TypeError, ValueError) as err:
            raise ConfigError(
                f"backend envpool: envpool {getattr(self.envpool, '__version__', '?')} cannot seed each env "
                f"({type(err).__name__}: {err}); pip install -U 'envpool>=1.2.5'"
            ) from None

    def make_pool(self, seeds: np.ndarray) -> Any:
        """A pool of one env per seed, env k seeded with seeds[k]."""
        return self.envpool.make(
            self.pool_id,
            env_type="gymnasium",
            num_envs=len(seeds),
            seed=envpool_seeds(seeds),
            num_threads=self.num_threads,
        )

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
        """Run the rows `source` hands out, a batch of `source.target` rows at a time (envpool's
        episode for each row's seed); returns the rows run and the results of all rows."""
        weights = np.atleast_2d(np.asarray(weights, dtype=np.float64))
        adapter = self.adapter(getattr(layout, "leaf", "linear"))
        act_dtype = np.int32 if adapter.discrete else np.float32
        loop = Lockstep(
            layout,
            weights,
            adapter,
            act_dtype,
            count,
            self.nsteps,
            arrays=True,
            collect=collect,
            control=self.control,
            shaping=shaping,
        )
        while (rows := source.take(source.target)).size:
            self._run_batch(loop, rows, np.asarray(seeds)[rows])
        return loop.taken(), loop.episodes()

    def _run_batch(self, loop: Lockstep, rows: np.ndarray, seeds: np.ndarray) -> None:
        """Step `rows` until every episode ends, in `LANES` groups of rows with a pool each:
        while one group's pool steps, this thread computes the next actions of another.

        A row's episode depends only on its seed and its own actions, and each group is its
        own lockstep (`Lockstep.twin`, writing into the same results), so the results do not
        depend on the grouping or on which pool answers first. The groups step in the compiled
        loop (`_run_compiled`) where they can, else in Python (`_Lane.step`), its reference.
        """
        n = LANES if rows.size >= LANES * LANE_MIN_ROWS else 1
        cuts = np.linspace(0, rows.size, n + 1).astype(int)
        lanes = [
            _Lane(self, loop if i == 0 else loop.twin(), rows[a:b], seeds[a:b])
            for i, (a, b) in enumerate(zip(cuts[:-1], cuts[1:]))
        ]
        try:
            for lane in lanes:
                lane.send()
            while lanes:
                if COMPILED_LOOP and all(lane.compiled() for lane in lanes):
                    _run_compiled(lanes)
                    continue
                for lane in list(lanes):
                    if not lane.step():
                        lanes.remove(lane)
        finally:
            for lane in lanes:  # after an error (e.g. `Aborted`): collect the steps in flight
                lane.drain()


#: groups of rows in flight per batch (`EnvpoolRunner._run_batch`), when a batch has at
#: least `LANE_MIN_ROWS` rows per group
LANES = 2
LANE_MIN_ROWS = 4
#: step the lanes in the compiled loop (`_step.Population.run`) where it can; False: in
#: Python (`_Lane.step`), its reference (the same results: tests/test_lane_loop.py)
COMPILED_LOOP = True


def _run_compiled(lanes: list[_Lane]) -> None:
    """Step `lanes` in the compiled loop until their rows end, an answer needs Python (booked
    here by `_Lane.finish`) or an error (raised here, once every lane knows where it stands);
    the lanes still in flight are left in `lanes`."""
    states, at, answer, error = lanes[0].loop.population.run(lanes)
    for lane, (n, t, pending) in zip(lanes, states):
        lane.sync(n, t, pending)
    if error is not None:
        raise error
    if at >= 0:
        lanes[at].finish(answer)
    lanes[:] = [lane for lane in lanes if lane.pending]


class _Lane:
    """One group of rows in flight: its pool (env k runs rows[k]) and its lockstep.

    `ids` and `obs` are the live rows' pool envs (sorted like `loop.live`) and float64
    observations, leading rows of this lane's own arrays, moved in place as rows end; the
    compiled loop (`_step.Population.run`) reads them and `pool_recv`, `pool_send`, `acts`
    and `loop` by name."""

    def __init__(self, runner: EnvpoolRunner, loop: Lockstep, rows: np.ndarray, seeds: np.ndarray) -> None:
        self.pool = runner.make_pool(seeds)
        self.loop = loop
        first, info = self.pool.reset()
        self.obs = np.empty((rows.size, first.shape[1]))
        self.obs[info["env_id"]] = first
        self.ids = np.arange(rows.size, dtype=np.int32)
        self.pool_send, self.pool_recv = step_calls(self.pool)
        self.pending = False
        self.sent: np.ndarray | None = None  # the actions of the step in flight (`_start`)
        self.acts: np.ndarray | None = None  # where the compiled loop writes its actions
        loop.join(rows)

    def send(self) -> None:
        """Compute the live rows' actions and start their step."""
        self._start(self.loop.actions(self.obs))

    def _start(self, acts: np.ndarray) -> None:
        """Send the live rows' actions, and hold them until the step is back. A safeguard:
        envpool's source wraps the sent arrays' memory without a reference (`NumpyToArray` in
        envpool/core/py_envpool.h) for threads that step after `_send` returns, and a freed
        array's memory goes to the next numpy array of its size. Not seen to matter with 1.2.5:
        with the actions freed and their memory refilled at once, 2-group runs still equaled
        1-group runs in 60 repeats."""
        self.pool_send(self.ids, acts)
        self.sent = acts
        self.pending = True

    def step(self) -> bool:
        """Wait for the step, book it and send the next one; whether rows are still live."""
        self.pending = False
        return self.finish(self.pool_recv())

    def finish(self, answer: tuple) -> bool:
        """Book a received step (the pool's env ids, observations, rewards, done, truncated) and
        send the next one; whether rows are still live."""
        got, o, r, done, trunc = answer
        ended = done | trunc
        if got.dtype != self.ids.dtype or got.tobytes() != self.ids.tobytes():
            # a sync pool answers in send order; in case not, reorder
            at = np.searchsorted(self.ids, got)
            r2, ended2 = np.empty_like(r), np.empty(ended.shape, dtype=bool)
            self.obs[at], r2[at], ended2[at] = o, r, ended
            r, ended = r2, ended2
        else:
            self.obs[...] = o
        keep = self.loop.end_step(self.obs, r, ended)  # float32 rewards add exactly to float64
        if keep is not None:
            self.ids, self.obs = keep_rows(keep, (self.ids, self.obs))
        if not self.ids.size:
            return False
        self.send()
        return True

    def compiled(self) -> bool:
        """Whether the compiled loop can step this lane: a step in flight, and a lockstep whose
        compiled population writes the pool's actions itself (int32 or clipped float32)."""
        loop = self.loop
        if not self.pending or self.sent is None or loop.population is None or loop.acts is np.float64:
            return False
        if self.acts is None:
            self.acts = np.empty((self.ids.size, *self.sent.shape[1:]), loop.acts)
        return True

    def sync(self, n: int, t: int, pending: bool) -> None:
        """Where the compiled loop left this lane: n rows live, t steps, a step in flight or not."""
        if t != self.loop.t:
            self.loop.stepped(t, n)
            self.ids, self.obs = self.ids[:n], self.obs[:n]
            if pending and self.acts is not None:
                self.sent = self.acts[:n]
        self.pending = pending

    def drain(self) -> None:
        """Receive a step still in flight (its results are dropped)."""
        if self.pending:
            self.pending = False
            self.pool_recv()


def step_calls(pool: Any) -> tuple[Callable[[np.ndarray, np.ndarray], None], Callable[[], tuple]]:
    """`send(env ids, actions)` and `recv() -> (env ids, obs, rewards, done, truncated)` of a pool:
    the flat calls where the pool's layout allows them, else the public ones."""
    return _flat_calls(pool) or _public_calls(pool)


def _flat_calls(pool: Any) -> tuple[Callable[[np.ndarray, np.ndarray], None], Callable[[], tuple]] | None:
    """envpool's flat C++ calls `_send`/`_recv`, for single-player pools of the layout checked here.

    Its public `send`/`recv` convert between the flat state list and gymnasium's tuple and
    dicts on every step (about 15-20 us). Here the actions already have the pool's dtype
    (the conversion `send` would make), and done and trunc are gymnasium's terminated and
    truncated; tests/test_envpool.py checks both give the same episodes.
    """
    keys = list(pool._state_keys)
    needed = ("info:env_id", "obs", "reward", "done", "trunc")
    if (
        list(pool._action_keys) != ["env_id", "players.env_id", "action"]
        or not set(needed) <= set(keys)
        or pool.spec.config.max_num_players != 1
    ):
        return None
    raw_send, raw_recv, act_dtype = pool._send, pool._recv, pool._spec._action_spec[-1][0]
    at = tuple(keys.index(k) for k in needed)
    i_id, i_obs, i_rew, i_done, i_trunc = at

    def send(ids: np.ndarray, acts: np.ndarray) -> None:
        raw_send([ids, ids, np.ascontiguousarray(acts, dtype=act_dtype)])  # single player: players = envs

    def recv() -> tuple:
        s = raw_recv()
        return s[i_id], s[i_obs], s[i_rew], s[i_done], s[i_trunc]

    return send, recv


def _public_calls(pool: Any) -> tuple[Callable[[np.ndarray, np.ndarray], None], Callable[[], tuple]]:
    """envpool's public `send`/`recv`."""

    def send(ids: np.ndarray, acts: np.ndarray) -> None:
        pool.send(acts, env_id=ids)

    def recv() -> tuple:
        o, r, terminated, truncated, info = pool.recv(reset=False, return_info=True)
        return info["env_id"], o, r, terminated, truncated

    return send, recv
