"""Every decision of the search loop, driven by a scripted evaluator (issue 16.1; thesis 1.2.2, 2.3.3).

`Scripted` stands in for `fitness.Evaluator`: it returns scores a test chooses (per call,
per individual, per episode) and episode lengths it fixes, and it reads each call's
purpose from the low two bits of the episode seeds. So each test states the scores the
search sees and checks what it decides: which candidate becomes the incumbent, when the
stagnation counter resets, when the tree grows and when it may not, when the run stops as
solved, when CMA-ES restarts, and how the budget is counted.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from tree_es import growth, search
from tree_es.config import TrainConfig
from tree_es.fitness import PURPOSES, Episodes
from tree_es.models import model_from_dict
from tree_es.optimizer import grown_covariance
from tree_es.policy import Adapter
from tree_es.signals import SignalFlag

PURPOSE_OF = {code: name for name, code in PURPOSES.items()}
OBS = gym.spaces.Box(-1.0, 1.0, (2,), dtype=np.float64)
Score = Callable[[int, np.ndarray, np.ndarray], Any]  # (call index, weights (P, n), seeds (E,)) -> (P, E)


def per_call(*values: Any) -> Score:
    """Call k of a purpose scores every individual and episode `values[k]` (the last repeats)."""
    return lambda k, W, seeds: values[min(k, len(values) - 1)]


def first_weight(k: int, W: np.ndarray, seeds: np.ndarray) -> np.ndarray:
    """Each individual scores its first weight: a test picks scores by picking candidates."""
    return W[:, :1]


def tilted(*bases: float) -> Score:
    """Call k scores bases[k] minus a tiny sphere term: a chosen best, but no flat fitness
    (pycma stops on a flat population)."""
    return lambda k, W, seeds: bases[min(k, len(bases) - 1)] - 1e-6 * (W**2).sum(1)[:, None]


class Scripted:
    """A fake `Evaluator`: scripted returns per purpose, fixed episode lengths, every call recorded."""

    def __init__(
        self,
        train: Score | None = None,
        validation: Score = first_weight,
        test: Score | None = None,
        lengths: dict[str, int] | None = None,
        counts: list[int] | None = None,
    ) -> None:
        self.score = {"train": train or tilted(0.0), "validation": validation, "test": test or per_call(0.0)}
        self.lengths = {"train": 10, "validation": 3, "test": 5, **(lengths or {})}
        self.counts = counts
        self.calls: list[tuple[str, np.ndarray, np.ndarray, bool]] = []
        self.control = SimpleNamespace(stop=lambda: None)  # what train's signal handler calls
        self.backend = "gymnasium"  # so the test episodes run on this evaluator too
        self.abort: dict[str, str] = {}  # purpose -> reason: abort the next evaluation of that purpose

    def adapter(self, leaf: str) -> Adapter:
        return Adapter.for_spaces("Stub-v0", OBS, gym.spaces.Discrete(2), leaf)

    def episodes(
        self, layout: Any, weights: np.ndarray, seeds: np.ndarray, count: bool = False, step_limit: int = 0, **_: Any
    ) -> Episodes:
        W = np.atleast_2d(np.asarray(weights, dtype=np.float64))
        assert W.ndim == 2 and W.shape[1] == layout.n_weights, "weights do not fit the layout"
        seeds = np.asarray(seeds)
        codes = set((seeds & 3).tolist())
        assert len(codes) == 1, "one evaluation mixes seeds of several purposes"
        purpose = PURPOSE_OF[codes.pop()]
        k = sum(1 for c in self.calls if c[0] == purpose)
        self.calls.append((purpose, W.copy(), seeds.copy(), count))
        P, E = W.shape[0], len(seeds)
        returns = np.array(np.broadcast_to(np.asarray(self.score[purpose](k, W, seeds), dtype=float), (P, E)))
        counts = None
        if count:
            counts = np.tile(np.asarray(self.counts if self.counts else [1] * layout.n_nodes), (P, 1))
        lengths = np.full((P, E), self.lengths[purpose])
        if purpose in self.abort:  # a signal arrives during this evaluation
            raise search.Aborted(self.abort.pop(purpose))
        if step_limit and lengths.sum() > step_limit:  # as the real evaluator: abort past the budget
            raise search.Aborted("budget")
        return Episodes(returns, lengths, ~np.isfinite(returns), counts)

    def purposes(self) -> list[str]:
        return [c[0] for c in self.calls]

    def close(self) -> None:
        pass


BASE = dict(
    env="CartPole-v1",
    leaf="constant",
    init_depth=1,
    popsize=4,
    episodes=2,
    val_episodes=4,
    test_episodes=3,
    max_env_steps=0,
    max_generations=1000,
    validate_every=1000,
    patience=3,
    max_nodes=15,
    seed=0,
)


def setup(ev: Scripted | None = None, **kw: Any) -> tuple[TrainConfig, Scripted, search.State]:
    config = TrainConfig(**{**BASE, **kw})
    ev = ev or Scripted()
    return config, ev, search._initial_state(config, ev)


def step(config: TrainConfig, ev: Scripted, state: search.State, threshold: float = math.nan) -> dict | None:
    """One generation of the loop, as `train` runs it; the row is logged (None: dropped, over budget)."""
    row = search._generation(config, ev, state, threshold, time.perf_counter())
    if row is not None:
        state.log.append(row)
    return row


def rows(state: search.State, key: str) -> list:
    return [r[key] for r in state.log]


# ---- the incumbent --------------------------------------------------------------------------
def candidates(*first: float, n: int) -> np.ndarray:
    """Candidate rows whose first weight (their validation score under `first_weight`) is given."""
    C = np.tile(np.linspace(0.1, 0.2, n), (len(first), 1)) + np.arange(len(first))[:, None]
    C[:, 0] = first
    return C


def test_incumbent_is_the_best_validated_candidate_ever() -> None:
    config, ev, state = setup()
    n = state.model.n_weights
    state.generation = 1
    first = candidates(1.0, 5.0, 3.0, n=n)
    assert search._validate(config, ev, state, first) == 5.0
    assert state.incumbent["val"] == 5.0 and state.incumbent["generation"] == 1
    np.testing.assert_array_equal(model_from_dict(state.incumbent["model"]).get_weights(), first[1])
    np.testing.assert_array_equal(state.current_best[0], first[1])
    state.generation = 2
    assert search._validate(config, ev, state, candidates(4.0, 2.0, n=n)) == 4.0  # worse: kept
    assert state.incumbent["val"] == 5.0 and state.incumbent["generation"] == 1
    state.generation = 3
    tie = candidates(5.0, -1.0, n=n)
    search._validate(config, ev, state, tie)  # a tie does not replace the earlier incumbent
    assert state.incumbent["generation"] == 1
    np.testing.assert_array_equal(model_from_dict(state.incumbent["model"]).get_weights(), first[1])
    state.generation = 4
    better = candidates(0.0, 6.5, n=n)
    search._validate(config, ev, state, better)
    assert (state.incumbent["val"], state.incumbent["generation"]) == (6.5, 4)
    np.testing.assert_array_equal(model_from_dict(state.incumbent["model"]).get_weights(), better[1])
    # validation: every candidate on the same fixed seeds, counted as validation steps
    assert ev.purposes() == ["validation"] * 4
    assert all(np.array_equal(c[2], ev.calls[0][2]) for c in ev.calls)
    assert len(ev.calls[0][2]) == config.val_episodes
    assert state.val_env_steps == (3 + 2 + 2 + 2) * config.val_episodes * 3
    assert state.env_steps == 0


def test_incumbent_standard_error_is_that_of_its_validation_returns() -> None:
    spread = np.array([-1.0, -1.0, 3.0, 3.0])  # mean +1, std 2, SE 2 / sqrt(4) = 1
    config, ev, state = setup(Scripted(validation=lambda k, W, s: W[:, :1] + spread))
    search._validate(config, ev, state, candidates(2.0, 7.0, n=state.model.n_weights))
    assert state.incumbent["val"] == 8.0 and state.incumbent["val_se"] == 1.0


def test_shape_best_tracks_the_current_shape_and_survives_growth() -> None:
    config, ev, state = setup()
    search._validate(config, ev, state, candidates(2.0, 1.0, n=state.model.n_weights))
    before = state.model.copy()
    before.set_weights(state.current_best[0])
    assert growth.grow_or_restart(config, ev, state) is True
    grown_w, val = state.current_best
    assert val == 2.0 and state.model.n_nodes == 5
    np.testing.assert_array_equal(grown_w, state.model.get_weights())
    np.testing.assert_array_equal(np.asarray(state.opt.mean), grown_w)  # CMA-ES restarts from it
    X = np.random.default_rng(0).normal(size=(64, 2)) * 3
    grown = state.model.copy()
    for x in X:  # the grown tree computes what the best validated weights computed
        np.testing.assert_array_equal(grown.tree.activate(x), before.tree.activate(x))


# ---- stagnation and patience ------------------------------------------------------------------
def test_train_stagnation_counts_generations_without_an_improvement_over_min_delta() -> None:
    bases = (1.0, 2.0, 2.2, 2.3, 2.4, 2.45, 9.0)
    config, ev, state = setup(Scripted(train=tilted(*bases)), stagnation="train", min_delta=0.5, patience=4)
    stalls = []
    for _ in bases:
        step(config, ev, state)
        stalls.append(state.stall)
    # 1 and 2 improve; 2.2 .. 2.45 are within min_delta of 2.0; the 4th of them hits patience,
    # the tree grows and the counter starts again, and 9.0 is an improvement on the new shape
    assert stalls == [0, 0, 1, 2, 3, 0, 0]
    assert rows(state, "grew") == [False] * 5 + [True, False]
    assert state.growths == 1 and state.model.n_nodes == 5
    assert state.ref_score == pytest.approx(9.0, abs=1e-3)
    # patience forced a validation before growing (gen 6), besides gen 1
    assert [not math.isnan(v) for v in rows(state, "val_score")] == [True] + [False] * 4 + [True, False]


def test_validation_stagnation_resets_whenever_validation_improves() -> None:
    # training scores soar, validation scores climb then stall: only validation counts
    config, ev, state = setup(
        Scripted(train=tilted(*[100.0 * k for k in range(1, 20)]), validation=per_call(1, 2, 3, 4, 5, 5)),
        stagnation="validation",
        validate_every=1,
        patience=3,
    )
    stalls = []
    for _ in range(8):
        step(config, ev, state)
        stalls.append(state.stall)
    assert stalls == [0, 0, 0, 0, 0, 1, 2, 0]
    assert rows(state, "grew") == [False] * 7 + [True]
    assert state.growths == 1


def test_validation_patience_forces_a_validation_whose_improvement_prevents_growth() -> None:
    config, ev, state = setup(
        Scripted(validation=per_call(1.0, 5.0, 5.0)),
        stagnation="validation",
        validate_every=10,
        patience=3,
    )
    for _ in range(7):
        step(config, ev, state)
    validated = [r["generation"] for r in state.log if not math.isnan(r["val_score"])]
    assert validated == [1, 4, 7]  # gen 1, then whenever the counter reaches patience
    assert rows(state, "val_score")[3] == 5.0 and rows(state, "grew") == [False] * 6 + [True]
    assert rows(state, "incumbent_val")[-1] == 5.0


def test_a_model_that_cannot_grow_ignores_stagnation() -> None:
    config, ev, state = setup(stagnation="train", min_delta=1e9, patience=2, model="linear")
    for _ in range(8):
        step(config, ev, state)
    assert state.stall == 7 and state.restarts == 0 and state.growths == 0
    assert not any(rows(state, "restarted"))


# ---- growth -------------------------------------------------------------------------------------
@pytest.mark.parametrize("max_nodes, growths, nodes", [(3, 0, 3), (4, 0, 3), (5, 1, 5), (6, 1, 5), (7, 2, 7)])
def test_growth_on_stagnation_up_to_max_nodes(max_nodes: int, growths: int, nodes: int) -> None:
    config, ev, state = setup(stagnation="train", min_delta=1e9, patience=2, max_nodes=max_nodes)
    for _ in range(12):
        step(config, ev, state)
    assert (state.growths, state.model.n_nodes, state.restarts) == (growths, nodes, growths)
    # gen 1 sets the reference, gens 2 and 3 stall: grow at 3, then again 3 generations later
    assert [r["generation"] for r in state.log if r["grew"]] == [3, 6][:growths]
    assert rows(state, "n_nodes")[-1] == nodes


def test_growth_off_never_grows() -> None:
    config, ev, state = setup(stagnation="train", min_delta=1e9, patience=2, growth="off")
    for _ in range(6):
        step(config, ev, state)
    assert state.growths == 0 and state.model.n_nodes == 3 and state.restarts == 0


@pytest.mark.parametrize("visits, grown_side", [([9, 7, 2], "left"), ([9, 3, 6], "right"), ([9, 4, 4], "left")])
def test_visits_growth_splits_the_most_visited_leaf(visits: list[int], grown_side: str) -> None:
    config, ev, state = setup(Scripted(counts=visits), growth="visits")
    state.current_best = (state.model.get_weights(), 1.0)
    growth.grow_or_restart(config, ev, state)
    root = state.model.tree.root
    assert not getattr(root, grown_side).is_leaf  # ties go to the leftmost leaf
    assert getattr(root, "right" if grown_side == "left" else "left").is_leaf
    assert ev.calls[-1][0] == "validation" and ev.calls[-1][3] is True  # counted on validation episodes
    assert state.val_env_steps == config.val_episodes * 3


def test_growth_sigma_and_sigma0_after_growth_and_restart() -> None:
    config, ev, state = setup(growth_sigma=0.05, sigma0=0.3)
    assert growth.grow_or_restart(config, ev, state) is True and state.opt.sigma == 0.05
    config, ev, state = setup(growth_sigma=0.05, sigma0=0.3, model="linear")
    assert growth.grow_or_restart(config, ev, state) is False and state.opt.sigma == 0.3


# ---- early stop: validation mean - 1 SE >= threshold -----------------------------------------
def spread_around(mean: float, half: float) -> Score:
    """Validation returns mean - half, mean - half, mean + half, mean + half: SE = half / 2."""
    return lambda k, W, s: np.array([mean - half, mean - half, mean + half, mean + half])


@pytest.mark.parametrize(
    "half, stop",
    [
        (2.0, True),  # 201 - 1 = 200 >= 200: exactly on the margin stops
        (3.0, False),  # 201 - 1.5 < 200: solved on average, not confidently
        (0.0, True),
    ],
)
def test_stop_as_solved_needs_the_standard_error_margin(half: float, stop: bool) -> None:
    config, ev, state = setup(Scripted(validation=spread_around(201.0, half)), validate_every=1)
    step(config, ev, state, threshold=200.0)
    assert state.solved_steps == state.env_steps == 80 and state.solved_generation == 1
    assert state.confidently_solved is stop
    assert search._budget_left(config, state) is (not stop)
    assert state.stop_reason == ("solved" if stop else None)


def test_below_the_threshold_is_not_solved_and_stop_on_solve_off_runs_on() -> None:
    config, ev, state = setup(Scripted(validation=spread_around(199.5, 0.0)), validate_every=1)
    step(config, ev, state, threshold=200.0)
    assert state.solved_steps is None and not state.confidently_solved
    config, ev, state = setup(Scripted(validation=spread_around(300.0, 0.0)), validate_every=1, stop_on_solve=False)
    step(config, ev, state, threshold=200.0)
    assert state.confidently_solved and search._budget_left(config, state) and state.stop_reason is None


def test_solved_is_judged_on_the_incumbent_not_the_latest_validation() -> None:
    # gen 1 validates 203 +- 6 (SE 3); gen 2 validates 150: the incumbent stays 203
    scores = [np.array([197.0, 197.0, 209.0, 209.0]), np.full(4, 150.0)]
    config, ev, state = setup(Scripted(validation=lambda k, W, s: scores[min(k, 1)]), validate_every=1)
    step(config, ev, state, threshold=201.0)
    step(config, ev, state, threshold=201.0)
    assert state.incumbent["val"] == 203.0 and state.solved_generation == 1
    assert not state.confidently_solved


def test_train_stops_once_confidently_solved(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    scores = [np.array([198.0, 198.0, 204.0, 204.0]), np.array([200.0, 200.0, 204.0, 204.0])]
    ev = Scripted(validation=lambda k, W, s: scores[min(k, 1)], test=per_call(250.0))
    monkeypatch.setattr(search, "Evaluator", lambda *a, **k: ev)
    rec = search.train(TrainConfig(**{**BASE, "validate_every": 1, "solve_threshold": 200.0}), tmp_path / "run")
    assert rec["stop_reason"] == "solved" and rec["generations"] == 2
    assert rec["steps_to_solve"] == 80 and rec["generation_solved"] == 1  # mean 201 >= 200 at gen 1, SE 1.5
    assert rec["solved"] is True and rec["test_mean"] == 250.0
    assert ev.purposes() == ["train", "validation", "train", "validation", "test"]


# ---- restarts -------------------------------------------------------------------------------------
def force_pycma_stop(state: search.State) -> None:
    state.opt.stop = lambda *a, **k: {"tolstagnation": 1}  # this ES instance only


@pytest.mark.parametrize("model", ["linear", "mlp"])
def test_pycma_stop_restarts_a_non_growing_model_from_its_best_validated_weights(model: str) -> None:
    config, ev, state = setup(model=model, hidden=(3,), sigma0=0.7)
    step(config, ev, state)
    step(config, ev, state)
    old_opt = state.opt
    force_pycma_stop(state)
    row = step(config, ev, state)
    assert row["restarted"] and not row["grew"]
    assert state.restarts == 1 and state.growths == 0 and state.opt is not old_opt
    assert not math.isnan(row["val_score"])  # a stop forces a validation first
    np.testing.assert_array_equal(np.asarray(state.opt.mean), state.current_best[0])
    assert state.opt.sigma == 0.7 and state.ref_score == -math.inf and state.stall == 0
    step(config, ev, state)
    assert state.restarts == 1  # the new ES runs on


def test_pycma_stop_grows_a_tree_that_can_grow_and_restarts_one_that_cannot() -> None:
    config, ev, state = setup()
    step(config, ev, state)
    force_pycma_stop(state)
    assert step(config, ev, state)["grew"] and state.model.n_nodes == 5
    config, ev, state = setup(max_nodes=3)
    step(config, ev, state)
    force_pycma_stop(state)
    row = step(config, ev, state)
    assert row["restarted"] and not row["grew"] and state.restarts == 1 and state.model.n_nodes == 3


def test_no_restart_when_the_budget_is_spent() -> None:
    config, ev, state = setup(max_generations=1)
    force_pycma_stop(state)
    row = step(config, ev, state)
    assert not row["restarted"] and state.restarts == 0 and state.stop_reason == "max_generations"


def test_restart_streams_differ_and_are_seeded() -> None:
    config, ev, a = setup(model="linear")
    growth.grow_or_restart(config, ev, a)
    _, _, b = setup(model="linear")
    growth.grow_or_restart(config, ev, b)
    xa, xb = np.asarray(a.opt.ask()), np.asarray(b.opt.ask())
    np.testing.assert_array_equal(xa, xb)  # same run seed: same restart
    _, _, c = setup(model="linear")
    first = np.asarray(c.opt.ask())
    assert not np.array_equal(first, xa)  # the restart draws from its own stream


# ---- budget accounting -----------------------------------------------------------------------------
def test_training_and_validation_steps_are_counted_apart() -> None:
    config, ev, state = setup(Scripted(lengths={"train": 7, "validation": 11}), validate_every=2)
    for _ in range(4):
        step(config, ev, state)
    assert state.env_steps == 4 * config.popsize * config.episodes * 7
    assert state.evaluations == 4 * config.popsize
    validations = ev.purposes().count("validation")  # gens 1, 2, 4: two candidates each
    assert validations == 3
    assert state.val_env_steps == 3 * 2 * config.val_episodes * 11
    assert rows(state, "env_steps") == [56 * g for g in (1, 2, 3, 4)]
    assert rows(state, "evaluations") == [4, 8, 12, 16]


def test_budget_left_stops_at_exactly_max_env_steps_and_max_generations() -> None:
    config, ev, state = setup(max_env_steps=160, max_generations=0)
    state.env_steps = 159
    assert search._budget_left(config, state) and state.stop_reason is None
    state.env_steps = 160
    assert not search._budget_left(config, state) and state.stop_reason == "max_env_steps"
    config, ev, state = setup(max_generations=5)
    state.generation = 4
    assert search._budget_left(config, state)
    state.generation = 5
    assert not search._budget_left(config, state) and state.stop_reason == "max_generations"


@pytest.mark.parametrize(
    "budget, generations, steps, val_steps, reason",
    [
        # 4 individuals x 2 episodes x 10 steps = 80 training steps a generation; validation
        # (2 candidates x 4 episodes x 3 steps = 24 a generation) is counted apart.
        # Generation 3 would pass 200: it is dropped, the budget counts as spent, and
        # CMA-ES's mean is validated once more (1 x 4 x 3 = 12 steps)
        ({"max_env_steps": 200, "max_generations": 0}, 2, 200, 2 * 24 + 12, "max_env_steps"),
        ({"max_env_steps": 0, "max_generations": 5}, 5, 400, 5 * 24, "max_generations"),
        ({"max_env_steps": 240, "max_generations": 5}, 3, 240, 3 * 24, "max_env_steps"),  # exactly the budget
    ],
)
def test_train_spends_exactly_its_budget(
    budget: dict,
    generations: int,
    steps: int,
    val_steps: int,
    reason: str,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    ev = Scripted()
    monkeypatch.setattr(search, "Evaluator", lambda *a, **k: ev)
    cfg = TrainConfig(**{**BASE, **budget, "validate_every": 1})
    rec = search.train(cfg, tmp_path / "run")
    assert (rec["generations"], rec["env_steps"], rec["stop_reason"]) == (generations, steps, reason)
    assert rec["val_env_steps"] == val_steps
    assert rec["test_env_steps"] == 3 * 5 and rec["evaluations"] == 4 * generations


def test_the_last_generation_is_always_validated() -> None:
    config, ev, state = setup(max_generations=4, validate_every=100)
    for _ in range(4):
        step(config, ev, state)
    assert [not math.isnan(v) for v in rows(state, "val_score")] == [True, False, False, True]


# ---- what CMA-ES is told, and the log row ----------------------------------------------------------
def test_cma_is_told_negated_scores_and_broken_individuals_come_last() -> None:
    scores = np.array([[3.0], [np.nan], [1.0], [2.0]])
    config, ev, state = setup(Scripted(train=lambda k, W, s: scores))
    told: list = []
    real_tell = state.opt.tell
    state.opt.tell = lambda X, f: (told.append(list(f)), real_tell(X, f))  # type: ignore[method-assign]
    row = step(config, ev, state)
    assert told == [[-3.0, -0.0, -1.0, -2.0]]  # the NaN individual: worst finite - 1 = 0
    assert (row["best"], row["mean"], row["std"]) == (3.0, 2.0, pytest.approx(np.std([3.0, 1.0, 2.0])))
    assert row["best_so_far"] == 3.0 and row["nonfinite"] == 2 and state.nonfinite == 2
    np.testing.assert_array_equal(ev.calls[1][1][0], ev.calls[0][1][0])  # the best is validated


def test_an_all_broken_generation_is_told_the_worst_value() -> None:
    config, ev, state = setup(Scripted(train=per_call(np.nan)))
    told: list = []
    real_tell = state.opt.tell
    state.opt.tell = lambda X, f: (told.append(list(f)), real_tell(X, f))  # type: ignore[method-assign]
    row = step(config, ev, state)
    assert told == [[-search.WORST] * 4]
    assert row["best"] == -math.inf and math.isnan(row["mean"]) and state.best_so_far == -math.inf


def test_training_seeds_are_new_each_generation_and_shared_by_the_population() -> None:
    config, ev, state = setup()
    step(config, ev, state)
    step(config, ev, state)
    train_calls = [c for c in ev.calls if c[0] == "train"]
    assert train_calls[0][1].shape == (4, state.model.n_weights) and len(train_calls[0][2]) == 2
    assert not set(train_calls[0][2].tolist()) & set(train_calls[1][2].tolist())


def test_a_signal_mid_generation_leaves_no_trace() -> None:
    config, ev, state = setup()
    step(config, ev, state)
    before = (state.generation, state.env_steps, state.evaluations, list(state.log))
    expected = np.asarray(state.opt.copy().ask())  # what the next generation draws
    ev.abort["train"] = "signal"
    with pytest.raises(search.Aborted) as stop:
        step(config, ev, state)
    assert stop.value.reason == "signal" and "signal" in str(stop.value)
    assert (state.generation, state.env_steps, state.evaluations, list(state.log)) == before
    step(config, ev, state)  # resumes as if never interrupted: the same population again
    aborted, redone = [c[1] for c in ev.calls if c[0] == "train"][-2:]
    np.testing.assert_array_equal(aborted, expected)
    np.testing.assert_array_equal(redone, expected)
    assert state.generation == 2


def test_solved_on_the_final_validation_of_a_spent_budget() -> None:
    # training would pass the budget at generation 2: the mean's validation then solves
    config, ev, state = setup(Scripted(validation=per_call(0.0, 300.0)), max_env_steps=120)
    step(config, ev, state, threshold=200.0)
    assert state.solved_steps is None
    assert step(config, ev, state, threshold=200.0) is None  # dropped
    assert state.generation == 1 and state.env_steps == 120 and state.stop_reason == "max_env_steps"
    assert ev.calls[-1][0] == "validation" and ev.calls[-1][1].shape == (1, state.model.n_weights)
    np.testing.assert_array_equal(ev.calls[-1][1][0], np.asarray(state.opt.mean))  # CMA-ES's mean
    assert state.incumbent["val"] == 300.0 and state.solved_steps == 120 and state.solved_generation == 1
    assert state.solved_wall is not None and state.confidently_solved


# ---- train: the run folder, checkpoints, signals (with the scripted evaluator) -------------------
def scripted_train(monkeypatch: pytest.MonkeyPatch, ev: Scripted) -> list[dict]:
    """Make `search.train` build `ev` instead of an Evaluator; returns the arguments it was built with."""
    import inspect

    from tree_es.fitness import Evaluator

    built: list[dict] = []

    def factory(*args: Any, **kwargs: Any) -> Scripted:
        built.append(dict(inspect.signature(Evaluator).bind(*args, **kwargs).arguments))
        return ev

    monkeypatch.setattr(search, "Evaluator", factory)
    return built


def test_train_writes_the_run_record_from_what_it_measured(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    test_returns = np.array([1.0, 5.0, 3.0])
    # the pruned tree (1 node, 2 weights) would score 1 more: the record must say the returns differ
    ev = Scripted(
        test=lambda k, W, s: test_returns + (W.shape[1] == 2), counts=[4, 4, 0], validation=per_call(2.0, 7.0, 4.0)
    )
    built = scripted_train(monkeypatch, ev)
    cfg = TrainConfig(
        **{
            **BASE,
            "max_generations": 3,
            "validate_every": 1,
            "growth": "off",
            "solve_threshold": 3.0,
            "env_kwargs": {"sutton_barto_reward": True},
            "nsteps": 77,
            "obs_scaling": "running",
            "stop_on_solve": False,
        }
    )
    rec = search.train(cfg, tmp_path / "run", workers=1)
    assert built == [
        {
            "env_id": "CartPole-v1",
            "env_kwargs": {"sutton_barto_reward": True},
            "nsteps": 77,
            "backend": "gymnasium",
            "workers": 1,
            "obs_scaling": "none",
            "wrappers": (),
        }
    ]
    expected = {
        "seed": 0,
        "label": "tree/constant",
        "workers": 1,
        "resumed_from_generation": None,
        "generations": 3,
        "evaluations": 12,
        "env_steps": 240,
        "val_env_steps": 3 * 2 * 4 * 3,
        "test_env_steps": 15,
        "test_mean": 3.0,
        "test_std": float(np.std(test_returns)),
        "test_median": 3.0,
        "test_min": 1.0,
        "test_max": 5.0,
        "test_nonfinite": 0,
        "incumbent_val": 7.0,
        "incumbent_generation": 2,
        "solve_threshold": 3.0,
        "solved": True,
        "steps_to_solve": 160,
        "generation_solved": 2,
        "n_nodes": 3,
        "n_nodes_pruned": 1,
        "pruned_returns_identical": False,
        "depth": 1,
        "n_weights": 7,
        "growths": 0,
        "restarts": 0,
        "nonfinite": 0,
        "stop_reason": "max_generations",
    }
    assert {k: rec[k] for k in expected} == expected
    assert rec["config"] == cfg.to_dict() and rec["wall_s"] >= 0
    run = tmp_path / "run"
    assert json_of(run / "run.json")["test_mean"] == 3.0
    seeds = search.episode_seeds(0, "test", 0, 3)
    eval_rows = (run / "eval.csv").read_text().splitlines()
    assert eval_rows[0] == "episode,seed,return,length"
    assert eval_rows[1:] == [f"{i},{s},{r},5" for i, (s, r) in enumerate(zip(seeds, test_returns))]
    assert [line.split(",")[0] for line in (run / "log.csv").read_text().splitlines()[1:]] == ["1", "2", "3"]
    assert json_of(run / "tree.json")["visits"] == [4, 4, 0]
    assert not (tmp_path / "run.checkpoint.pkl").exists()


def json_of(path: Path) -> Any:
    import json

    return json.loads(path.read_text())


def test_train_is_not_solved_below_the_threshold_and_counts_restarts(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    ev = Scripted(test=per_call(2.0))
    scripted_train(monkeypatch, ev)
    cfg = TrainConfig(
        **{**BASE, "max_generations": 7, "solve_threshold": 3.0, "stagnation": "train", "min_delta": 1e9, "patience": 2}
    )
    rec = search.train(cfg, tmp_path / "run")
    assert rec["solved"] is False and rec["steps_to_solve"] is None and rec["wall_to_solve"] is None
    assert (rec["growths"], rec["restarts"], rec["n_nodes"]) == (2, 2, 7)


def _dying(ev: Scripted, at: int) -> None:
    """Make the training evaluation of generation `at` raise KeyboardInterrupt (a killed job)."""
    real = ev.score["train"]

    def score(k: int, W: np.ndarray, seeds: np.ndarray) -> Any:
        if k == at - 1:
            raise KeyboardInterrupt
        return real(k, W, seeds)

    ev.score["train"] = score


def test_train_resumes_from_its_checkpoint_into_the_same_files(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    cfg = TrainConfig(**{**BASE, "max_generations": 5, "validate_every": 2, "checkpoint_every": 2})
    scripted_train(monkeypatch, Scripted())
    ref = search.train(cfg, tmp_path / "ref")
    ev = Scripted()
    _dying(ev, at=4)
    scripted_train(monkeypatch, ev)
    with pytest.raises(KeyboardInterrupt):
        search.train(cfg, tmp_path / "run")
    ckpt = tmp_path / "run.checkpoint.pkl"
    assert search.load_checkpoint(ckpt, cfg).generation == 2
    scripted_train(monkeypatch, Scripted())
    rec = search.train(cfg, tmp_path / "run")
    assert rec["resumed_from_generation"] == 2 and not ckpt.exists()
    for key in ("generations", "env_steps", "val_env_steps", "incumbent_val", "test_mean"):
        assert rec[key] == ref[key]
    assert (tmp_path / "run" / "tree.json").read_bytes() == (tmp_path / "ref" / "tree.json").read_bytes()
    # `fresh` ignores a checkpoint; another checkpoint path is used when given
    _dying(ev2 := Scripted(), at=3)
    scripted_train(monkeypatch, ev2)
    other = tmp_path / "elsewhere.pkl"
    with pytest.raises(KeyboardInterrupt):
        search.train(cfg, tmp_path / "again", checkpoint_path=other)
    assert other.exists() and not (tmp_path / "again.checkpoint.pkl").exists()
    scripted_train(monkeypatch, Scripted())
    assert search.train(cfg, tmp_path / "again", checkpoint_path=other, fresh=True)["resumed_from_generation"] is None


def _checkpoint_of_another_config(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> TrainConfig:
    """Leave run.checkpoint.pkl of a run killed after generation 1 and return a config that
    differs from that run's in popsize (the next training is scripted to finish)."""
    cfg = TrainConfig(**{**BASE, "max_generations": 3, "checkpoint_every": 1})
    ev = Scripted()
    _dying(ev, at=2)
    scripted_train(monkeypatch, ev)
    with pytest.raises(KeyboardInterrupt):
        search.train(cfg, tmp_path / "run")
    scripted_train(monkeypatch, Scripted())
    return TrainConfig(**{**BASE, "max_generations": 3, "checkpoint_every": 1, "popsize": 6})


def test_train_refuses_or_moves_a_checkpoint_of_another_config(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    other = _checkpoint_of_another_config(tmp_path, monkeypatch)
    ckpt = tmp_path / "run.checkpoint.pkl"
    with pytest.raises(search.CheckpointMismatch, match="popsize"):
        search.train(other, tmp_path / "run")
    assert ckpt.exists()
    rec = search.train(other, tmp_path / "run", on_mismatch="move")
    assert rec["resumed_from_generation"] is None and rec["evaluations"] == 18
    assert [p.name.split(".refused-")[0] for p in tmp_path.glob("run.checkpoint.pkl.refused-*")] == [
        "run.checkpoint.pkl"
    ]


def _sigterm_in_generation_2(ev: Scripted) -> None:
    """Make `ev` send this process a SIGTERM while it scores generation 2's training episodes."""
    import os
    import signal

    real = ev.score["train"]

    def score(k: int, W: np.ndarray, seeds: np.ndarray) -> Any:
        if k == 1:
            os.kill(os.getpid(), signal.SIGTERM)  # arrives during generation 2
        return real(k, W, seeds)

    ev.score["train"] = score


def test_a_signal_checkpoints_and_stops_after_the_generation(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import signal

    cfg = TrainConfig(**{**BASE, "max_generations": 6, "checkpoint_every": 100})
    ev = Scripted()
    stopped: list[bool] = []
    ev.control = SimpleNamespace(stop=lambda: stopped.append(True))
    _sigterm_in_generation_2(ev)
    scripted_train(monkeypatch, ev)
    with pytest.raises(
        search.Interrupted, match="stopped by signal 15 after generation 2; checkpoint .*again to resume"
    ):
        search.train(cfg, tmp_path / "run")
    assert stopped == [True]  # the evaluator was told to abort
    assert search.load_checkpoint(tmp_path / "run.checkpoint.pkl", cfg).generation == 2
    assert signal.getsignal(signal.SIGTERM) is not None  # the previous handler is back
    scripted_train(monkeypatch, Scripted())
    assert search.train(cfg, tmp_path / "run")["resumed_from_generation"] == 2


@pytest.mark.parametrize("scaling, saved", [("none", "none"), ("bounds", "bounds"), ("running", "none")])
def test_scaling_of_saved_models(scaling: str, saved: str) -> None:
    assert search.scaling_of(TrainConfig(obs_scaling=scaling)) == saved


def test_warm_growth_restarts_cma_with_the_carried_distribution() -> None:
    config, ev, state = setup(growth_restart="warm", init_depth=1)
    for _ in range(4):  # let CMA-ES adapt a covariance
        step(config, ev, state)
    shadow = copy.deepcopy(state)  # the same growth on a copy gives the expected distribution
    shadow.model.set_weights(shadow.current_best[0])
    source, group = shadow.model.grow(shadow.growth_rng, init_scale=config.init_scale)
    expected = grown_covariance(shadow.opt.distribution(), source, group)
    assert growth.grow_or_restart(config, ev, state) is True
    np.testing.assert_array_equal(state.model.get_weights(), shadow.model.get_weights())
    np.testing.assert_array_equal(np.asarray(state.opt.mean), shadow.model.get_weights())
    assert state.opt.sigma == pytest.approx(np.sqrt(np.mean(np.diag(expected))), rel=1e-12)
    np.testing.assert_allclose(state.opt.distribution(), expected, rtol=1e-10, atol=1e-300)


def test_visits_growth_counts_on_the_validation_seeds_and_adds_their_steps() -> None:
    config, ev, state = setup(Scripted(counts=[9, 7, 2]), growth="visits")
    state.current_best = (state.model.get_weights(), 1.0)
    state.val_env_steps = 100
    growth.grow_or_restart(config, ev, state)
    np.testing.assert_array_equal(ev.calls[-1][2], search.episode_seeds(0, "validation", 0, config.val_episodes))
    assert state.val_env_steps == 100 + config.val_episodes * 3


def test_growing_a_single_leaf_draws_the_new_root_with_init_scale() -> None:
    config, ev, state = setup(init_depth=0, init_scale=5.0)
    growth.grow_or_restart(config, ev, state)
    root = state.model.tree.root.fn.weights
    assert state.model.n_nodes == 3 and np.abs(root).max() <= 5.0 and np.abs(root).max() > 0.1


def test_training_backend_falls_back_to_gymnasium_only_without_envpool(capsys: pytest.CaptureFixture[str]) -> None:
    import importlib.util

    assert search.training_backend("gymnasium") == "gymnasium"
    assert capsys.readouterr().err == ""
    if importlib.util.find_spec("envpool") is None:
        assert search.training_backend("envpool") == "gymnasium"
        assert "envpool is not installed here, training on gymnasium instead" in capsys.readouterr().err
    else:
        assert search.training_backend("envpool") == "envpool"


# ---- the decisions a mutation run found untested: stagnation, budgets, validation candidates ----------
class Collecting(Scripted):
    """`Scripted` that records the leaf it is asked to adapt and each call's `collect` flag
    ("missing" when not passed), and, when asked to collect, reports observation sums: every
    row (individual, episode) adds (2, -4) to the sum and (1, 20) to the squares."""

    def __init__(self, **kw: Any) -> None:
        super().__init__(**kw)
        self.leaves: list[str] = []
        self.collect: list[Any] = []

    def adapter(self, leaf: str) -> Adapter:
        self.leaves.append(leaf)
        return super().adapter(leaf)

    def episodes(self, layout: Any, weights: np.ndarray, seeds: np.ndarray, **kw: Any) -> Episodes:
        self.collect.append(kw.get("collect", "missing"))
        ep = super().episodes(layout, weights, seeds, count=kw.get("count", False), step_limit=kw.get("step_limit", 0))
        if kw.get("collect"):
            rows = ep.returns.size
            ep = Episodes(
                ep.returns,
                ep.lengths,
                ep.nonfinite,
                ep.counts,
                np.tile([2.0, -4.0], (rows, 1)),
                np.tile([1.0, 20.0], (rows, 1)),
            )
        return ep


def rng_state(*entropy: int) -> dict:
    return np.random.default_rng(np.random.SeedSequence(list(entropy))).bit_generator.state


@pytest.mark.parametrize(
    "kw",
    [
        {"leaf": "perceptron", "init_depth": 2, "init_scale": 5.0},
        {"model": "mlp", "hidden": (3,), "init_scale": 0.25},
    ],
)
def test_initial_state_builds_the_model_from_the_init_stream_with_the_configs_settings(kw: dict) -> None:
    from tree_es.models import build_model

    config = TrainConfig(**{**BASE, "seed": 3, **kw})
    ev = Collecting()
    state = search._initial_state(config, ev)
    assert ev.leaves == [config.leaf]  # the adapter of the configured leaf
    init = np.random.default_rng(np.random.SeedSequence([3, 1, 0]))  # stream "init" = code 1, index 0
    expected = build_model(
        config.model,
        2,
        2,
        init,
        leaf=config.leaf,
        init_depth=config.init_depth,
        hidden=config.hidden,
        init_scale=config.init_scale,
    )
    np.testing.assert_array_equal(state.model.get_weights(), expected.get_weights())
    assert state.model.n_weights == expected.n_weights
    assert state.growth_rng.bit_generator.state == rng_state(3, 2, 0)  # stream "growth" = code 2
    assert state.generation == 0 and state.obs_stats is None


def test_running_obs_scaling_collects_the_training_observations_and_folds_them_in() -> None:
    config = TrainConfig(**{**BASE, "obs_scaling": "running"})
    ev = Collecting()
    state = search._initial_state(config, ev)
    assert isinstance(state.obs_stats, search.RunningStats) and state.obs_stats.dim == 2
    assert state.obs_stats.count == 0.0
    step(config, ev, state)
    assert ev.collect == [True, "missing"]  # training collects, validation does not
    # 4 individuals x 2 episodes of 10 steps; each row adds (2, -4) and (1, 20)
    assert state.obs_stats.count == 80.0
    np.testing.assert_array_equal(state.obs_stats.total, [16.0, -32.0])
    np.testing.assert_array_equal(state.obs_stats.squares, [8.0, 160.0])
    config = TrainConfig(**BASE)
    ev = Collecting()
    state = search._initial_state(config, ev)
    step(config, ev, state)
    assert state.obs_stats is None and ev.collect == [False, "missing"]


def test_cma_es_prints_nothing(capsys: pytest.CaptureFixture[str]) -> None:
    config, ev, state = setup()
    for _ in range(3):
        step(config, ev, state)
    assert capsys.readouterr() == ("", "")


def test_validation_uses_the_validation_seeds_and_a_tie_keeps_the_shapes_earlier_best() -> None:
    config, ev, state = setup()
    n = state.model.n_weights
    first = candidates(5.0, 1.0, n=n)
    search._validate(config, ev, state, first)
    np.testing.assert_array_equal(ev.calls[0][2], search.episode_seeds(0, "validation", 0, config.val_episodes))
    search._validate(config, ev, state, candidates(-1.0, 5.0, n=n))  # the same 5.0, other weights
    np.testing.assert_array_equal(state.current_best[0], first[0])
    assert state.current_best[1] == 5.0
    np.testing.assert_array_equal(ev.calls[1][2], ev.calls[0][2])


def test_solved_exactly_at_the_threshold() -> None:
    config, ev, state = setup(Scripted(validation=spread_around(200.0, 0.0)), validate_every=1)
    step(config, ev, state, threshold=200.0)
    assert state.solved_steps == 80 and state.solved_generation == 1 and state.confidently_solved


def test_train_stagnation_needs_more_than_min_delta() -> None:
    bases = (1.0, 1.5)
    train = lambda k, W, s: bases[k] - np.arange(4.0)[:, None]  # noqa: E731  best: exactly bases[k]
    config, ev, state = setup(Scripted(train=train), stagnation="train", min_delta=0.5)
    step(config, ev, state)
    assert (state.stall, state.ref_score) == (0, 1.0)
    step(config, ev, state)  # 1.5 is not more than 1.0 + 0.5
    assert (state.stall, state.ref_score) == (1, 1.0)


def test_validation_stagnation_needs_more_than_min_delta_above_the_reference() -> None:
    config, ev, state = setup(
        Scripted(validation=per_call(5.0, 4.5)), stagnation="validation", min_delta=1.0, validate_every=1
    )
    step(config, ev, state)
    assert (state.stall, state.ref_score) == (0, 5.0)
    step(config, ev, state)  # 4.5 is below the reference: a stall
    assert (state.stall, state.ref_score) == (1, 5.0)


def test_the_generations_best_skips_broken_individuals_wherever_they_are() -> None:
    scores = np.array([[1.0], [np.nan], [5.0], [2.0]])
    config, ev, state = setup(Scripted(train=lambda k, W, s: scores))
    row = step(config, ev, state)
    assert row["best"] == 5.0
    np.testing.assert_array_equal(ev.calls[1][1][0], ev.calls[0][1][2])  # individual 2 is validated


def test_nonfinite_episodes_add_up_over_generations() -> None:
    scores = np.array([[np.nan], [1.0], [2.0], [3.0]])
    config, ev, state = setup(Scripted(train=lambda k, W, s: scores))
    step(config, ev, state)
    step(config, ev, state)
    assert rows(state, "nonfinite") == [2, 2] and state.nonfinite == 4


def test_visits_growth_in_the_loop_counts_with_the_evaluator() -> None:
    config, ev, state = setup(
        Scripted(counts=[9, 3, 6]), growth="visits", stagnation="train", min_delta=1e9, patience=2
    )
    for _ in range(3):
        step(config, ev, state)
    assert rows(state, "grew") == [False, False, True]
    assert [c[3] for c in ev.calls].count(True) == 1  # one counting evaluation, for the growth
    assert not state.model.tree.root.right.is_leaf and state.model.tree.root.left.is_leaf


def test_training_backend_looks_for_envpool_only_when_it_is_asked_for(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    found: dict[str, Any] = {"envpool": None}
    monkeypatch.setattr(search, "importlib", SimpleNamespace(util=SimpleNamespace(find_spec=found.get)))
    assert search.training_backend("gymnasium") == "gymnasium"
    assert capsys.readouterr().err == ""
    assert search.training_backend("envpool") == "gymnasium"
    assert capsys.readouterr().err == (
        "tree-es: envpool is not installed here, training on gymnasium instead "
        "(the README's locked install has it on Linux x86_64)\n"
    )
    found["envpool"] = object()
    assert search.training_backend("envpool") == "envpool"
    assert capsys.readouterr().err == ""


def test_warm_covariance_is_none_without_a_distribution() -> None:
    assert grown_covariance(None, np.array([0, 1, -1]), np.array([0, 0, 1])) is None


def test_the_first_signal_sets_the_flag_and_the_second_gives_up() -> None:
    called: list[bool] = []
    flag = SignalFlag(lambda: called.append(True))
    try:
        flag._handle(15, None)
    except KeyboardInterrupt:  # as a test failure, not as an interrupted pytest
        pytest.fail("the first signal gave up at once")
    assert flag.signum == 15 and called == [True]
    with pytest.raises(KeyboardInterrupt):
        flag._handle(2, None)
    assert flag.signum == 15 and called == [True]


def test_train_reads_wall_time_across_checkpoints(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import csv

    tick = 0.2578125  # 33/128: every sum below is exact
    clock = [100.0]
    monkeypatch.setattr(search, "time", SimpleNamespace(perf_counter=lambda: clock[0]))
    ev = Scripted(validation=per_call(0.0, 5.0, 1.0))
    real = ev.score["train"]

    def train_score(k: int, W: np.ndarray, seeds: np.ndarray) -> Any:
        clock[0] += tick  # only training takes time
        return real(k, W, seeds)

    ev.score["train"] = train_score
    scripted_train(monkeypatch, ev)
    cfg = TrainConfig(
        **{
            **BASE,
            "max_generations": 3,
            "validate_every": 1,
            "checkpoint_every": 1,
            "solve_threshold": 3.0,
            "stop_on_solve": False,
            "growth": "off",
        }
    )
    rec = search.train(cfg, tmp_path / "run")
    assert rec["wall_s"] == round(3 * tick, 3) == 0.773
    assert rec["wall_to_solve"] == round(2 * tick, 3) == 0.516  # solved at generation 2
    with (tmp_path / "run" / "log.csv").open() as f:
        assert [float(r["wall_s"]) for r in csv.DictReader(f)] == [0.258, 0.516, 0.773]


def test_train_defaults_one_worker_and_no_progress_lines(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = TrainConfig(**{**BASE, "max_generations": 3})
    built = scripted_train(monkeypatch, Scripted())
    rec = search.train(cfg, tmp_path / "run")
    assert built[0]["workers"] == 1 and rec["workers"] == 1
    assert capsys.readouterr().err == ""
    scripted_train(monkeypatch, Scripted())
    search.train(cfg, tmp_path / "again", progress=60.0)
    lines = capsys.readouterr().err.splitlines()
    assert (
        len(lines) == 1 and "] gen 1  steps 80 (33.3%)  best " in lines[0]
    )  # the first after generation 1, then every 60 s


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"env_kwargs": {"bogus": 1}}, "env_kwargs: CartPole-v1 does not accept 'bogus'"),
        ({"wrappers": ("GrayscaleObservation",)}, "wrappers: GrayscaleObservation cannot wrap CartPole-v1"),
    ],
)
def test_train_checks_the_env_before_writing_anything(
    kw: dict, match: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from tree_es.config import ConfigError

    scripted_train(monkeypatch, Scripted())
    with pytest.raises(ConfigError, match=match):
        search.train(TrainConfig(**{**BASE, "max_generations": 2, **kw}), tmp_path / "run")
    assert list(tmp_path.iterdir()) == []


def test_train_fresh_ignores_a_checkpoint_of_another_config(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    other = _checkpoint_of_another_config(tmp_path, monkeypatch)
    rec = search.train(other, tmp_path / "run", fresh=True)
    assert rec["resumed_from_generation"] is None and rec["evaluations"] == 18


def test_a_moved_checkpoint_is_named_on_stderr(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import re

    other = _checkpoint_of_another_config(tmp_path, monkeypatch)
    capsys.readouterr()
    ckpt = tmp_path / "run.checkpoint.pkl"
    search.train(other, tmp_path / "run", on_mismatch="move")
    (moved,) = tmp_path.glob("run.checkpoint.pkl.refused-*")
    out, err = capsys.readouterr()
    assert out == ""
    assert re.fullmatch(
        rf"checkpoint {re.escape(str(ckpt))} belongs to another config \(differs in: [^;]*popsize[^;]*\); "
        rf"moved it to {re.escape(str(moved))} and starting fresh\n",
        err,
    ), err


def test_a_signal_that_aborts_the_generation_checkpoints_the_one_before(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    cfg = TrainConfig(**{**BASE, "max_generations": 6, "checkpoint_every": 100})
    ev = Scripted()
    ev.control = SimpleNamespace(stop=lambda: ev.abort.__setitem__("train", "signal"))  # aborts at once
    _sigterm_in_generation_2(ev)
    scripted_train(monkeypatch, ev)
    with pytest.raises(search.Interrupted, match="stopped by signal 15 after generation 1; checkpoint"):
        search.train(cfg, tmp_path / "run")
    state = search.load_checkpoint(tmp_path / "run.checkpoint.pkl", cfg)
    assert state.generation == 1 and [r["generation"] for r in state.log] == [1]
    assert (tmp_path / "run" / "log.csv").read_text().splitlines()[1].split(",")[0] == "1"
    assert len((tmp_path / "run" / "log.csv").read_text().splitlines()) == 2


def test_an_all_broken_generation_computes_no_statistic_of_an_empty_population() -> None:
    import warnings

    config, ev, state = setup(Scripted(train=per_call(np.nan)))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # numpy's "Mean of empty slice" would be an error
        row = step(config, ev, state)
    assert math.isnan(row["mean"]) and math.isnan(row["std"]) and row["best"] == -math.inf


# ---- restart schedules (tree_es.optimizer.Restarts) through the loop -------------------------------
def test_a_stalled_incumbent_restarts_a_linear_model_with_a_doubled_population() -> None:
    config, ev, state = setup(
        Scripted(validation=per_call(1.0)), model="linear", restarts="ipop", restart_patience=3, validate_every=1
    )
    got = [step(config, ev, state) for _ in range(8)]
    popsizes = [r["popsize"] for r in got if r is not None]
    restarted = [r["generation"] for r in got if r is not None and r["restarted"]]
    assert restarted == [4, 7]  # generation 1 sets the incumbent; 3 generations without a better one
    assert popsizes == [4, 4, 4, 4, 8, 8, 8, 16]
    assert state.restarts == 2 and state.growths == 0


def test_a_tree_that_can_still_grow_grows_instead_of_restarting_on_a_stalled_incumbent() -> None:
    config, ev, state = setup(
        Scripted(validation=per_call(1.0)), restarts="ipop", restart_patience=2, patience=100, validate_every=1
    )
    for _ in range(5):
        row = step(config, ev, state)
        assert row is not None and not row["restarted"]
    assert state.restarts == 0


def test_a_growth_restart_keeps_the_step_size_with_growth_restart_sigma() -> None:
    config, ev, state = setup(growth_restart="sigma", sigma0=0.9)
    for _ in range(3):
        step(config, ev, state)
    sigma = state.opt.sigma
    assert sigma != 0.9
    assert growth.grow_or_restart(config, ev, state) is True
    assert state.opt.sigma == sigma
    cov = state.opt.distribution()
    assert cov is not None
    np.testing.assert_array_equal(cov, np.diag(np.diag(cov)))  # a fresh covariance: no correlations
    np.testing.assert_allclose(np.diag(cov), sigma**2, rtol=1e-3)


def test_a_signal_during_validation_finishes_the_generation() -> None:
    config, ev, state = setup(validate_every=1)
    step(config, ev, state)
    ev.abort["validation"] = "signal"  # arrives after CMA-ES was told: the validation is redone
    row = step(config, ev, state)
    assert row is not None and row["generation"] == 2 and not math.isnan(row["val_score"])
    assert ev.purposes() == ["train", "validation", "train", "validation", "validation"]
    assert [r["generation"] for r in state.log] == [1, 2]
