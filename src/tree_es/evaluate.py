"""`tree-es evaluate`: a saved model (tree.json) on test episodes, as the run's own test measured it.

The episodes are the test seeds of a run seed (`fitness.episode_seeds`, purpose "test"): the
run's own seed from the run.json beside the model unless one is given, so that evaluating a
shipped run with its defaults replays exactly the episodes behind its eval.csv.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .config import MAX_SEED, MAX_VAL_EPISODES, ConfigError
from .fitness import Episodes, Evaluator, episode_seeds
from .modelfile import load_model, model_shape
from .records import read_run_record
from .safeio import printable
from .tree import TreeFormatError

__all__ = ["Evaluation", "evaluate_model", "run_seed_of"]


@dataclass(frozen=True)
class Evaluation:
    """What `evaluate_model` measured: the env, the run seed, its test seeds and their episodes."""

    env: str
    seed: int
    seeds: np.ndarray
    episodes: Episodes

    @property
    def returns(self) -> np.ndarray:
        """One return per episode."""
        return self.episodes.returns[0]

    def rows(self) -> list[dict]:
        """One row per episode (episode, seed, return, length), as `--csv` writes them."""
        return [
            {"episode": i, "seed": int(s), "return": float(x), "length": int(n)}
            for i, (s, x, n) in enumerate(zip(self.seeds, self.returns, self.episodes.lengths[0]))
        ]


def run_seed_of(model_path: Path) -> int:
    """The seed of the run a tree.json belongs to (its run.json's), 0 for a model outside a run folder."""
    record = read_run_record(model_path.parent) if model_path.name == "tree.json" else None
    seed = record.get("seed", 0) if record else 0
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise TreeFormatError(f"{model_path.parent / 'run.json'}: 'seed' must be an integer >= 0; pass --seed")
    return seed


def evaluate_model(model_path: Path, episodes: int, seed: int | None, backend: str) -> Evaluation:
    """The model in `model_path` on `episodes` test episodes of run seed `seed` (None: the run's own)."""
    if not 1 <= episodes <= MAX_VAL_EPISODES:
        raise ConfigError(f"--episodes: expected an integer from 1 to {MAX_VAL_EPISODES:,}, got {episodes}")
    if seed is not None and not 0 <= seed <= MAX_SEED:
        raise ConfigError(f"--seed: expected an integer from 0 to {MAX_SEED}, got {seed}")
    model, meta = load_model(model_path)
    seed = run_seed_of(model_path) if seed is None else seed
    seeds = episode_seeds(seed, "test", 0, episodes)
    with Evaluator(
        meta["env"],
        meta.get("env_kwargs") or {},
        0,
        backend,
        obs_scaling=meta.get("obs_scaling", "none"),
        wrappers=tuple(meta.get("wrappers") or ()),
    ) as ev:
        adapter = ev.adapter(meta.get("leaf") or "linear")
        shape = model_shape(model)
        if shape != (adapter.n_inputs, adapter.n_outputs):
            raise TreeFormatError(
                f"{model_path}: the model maps {shape[0]} inputs to {shape[1]} outputs, but {printable(meta['env'])} "
                f"has {adapter.n_inputs} observations and {adapter.n_outputs} actions"
            )
        ep = ev.episodes(model.layout(), model.get_weights()[None, :], seeds)
    return Evaluation(meta["env"], seed, seeds, ep)
