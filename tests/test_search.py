"""The search loop: solving CartPole, determinism, workers, the three models, checkpoints."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from tree_es import search
from tree_es.config import TrainConfig
from tree_es.optimizer import grown_covariance
from tree_es.records import WALL_COLUMNS
from tree_es.search import load_checkpoint, train


def read_log(path: Path) -> list[dict[str, str]]:
    with path.open() as f:
        return [{k: v for k, v in row.items() if k not in WALL_COLUMNS} for row in csv.DictReader(f)]


def same_run(a: Path, b: Path) -> None:
    assert read_log(a / "log.csv") == read_log(b / "log.csv")
    assert (a / "tree.json").read_bytes() == (b / "tree.json").read_bytes()
    assert (a / "eval.csv").read_bytes() == (b / "eval.csv").read_bytes()


def test_cartpole_constant_leaves_solve(tmp_path: Path) -> None:
    rec = train(TrainConfig(env="CartPole-v1", leaf="constant", init_depth=0, seed=0), tmp_path / "cp")
    assert rec["solved"] and rec["test_mean"] >= 475
    assert rec["n_nodes"] >= 3 and rec["growths"] >= 1  # a constant leaf alone cannot balance
    assert rec["steps_to_solve"] is not None and rec["steps_to_solve"] <= rec["env_steps"]
    log = read_log(tmp_path / "cp" / "log.csv")
    assert [int(r["generation"]) for r in log] == list(range(1, len(log) + 1))
    assert any(r["grew"] == "true" for r in log)
    run = json.loads((tmp_path / "cp" / "run.json").read_text())
    assert set(run["versions"]) >= {"python", "numpy", "gymnasium", "cma", "box2d"}
    assert run["config"]["seed"] == 0 and run["seed"] == 0


SMALL = dict(
    env="LunarLander-v3",
    leaf="linear",
    init_depth=1,
    popsize=6,
    episodes=2,
    max_generations=8,
    max_env_steps=0,
    validate_every=3,
    val_episodes=3,
    test_episodes=4,
    patience=3,
    seed=3,
)


def test_same_seed_same_files_any_workers(tmp_path: Path) -> None:
    cfg = TrainConfig(**SMALL)
    train(cfg, tmp_path / "a", workers=1)
    train(cfg, tmp_path / "b", workers=1)
    train(cfg, tmp_path / "c", workers=2)
    same_run(tmp_path / "a", tmp_path / "b")
    same_run(tmp_path / "a", tmp_path / "c")


@pytest.mark.parametrize("model", ["tree", "linear", "mlp"])
def test_one_training_function_for_every_model(tmp_path: Path, model: str, monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[str] = []
    real = search._generation

    def spy(config, *a, **k):  # type: ignore[no-untyped-def]
        calls.append(config.model)
        return real(config, *a, **k)

    monkeypatch.setattr(search, "_generation", spy)
    cfg = TrainConfig(
        env="Pendulum-v1",
        model=model,
        leaf="perceptron",
        popsize=4,
        episodes=1,
        max_generations=3,
        max_env_steps=0,
        val_episodes=1,
        test_episodes=2,
        hidden=(4,),
    )
    rec = train(cfg, tmp_path / model)
    assert calls == [model] * 3
    assert rec["label"] == {"tree": "tree/perceptron", "linear": "linear", "mlp": "mlp"}[model]
    assert {p.name for p in (tmp_path / model).iterdir()} == {"log.csv", "tree.json", "eval.csv", "run.json"}


def test_resume_from_checkpoint_gives_identical_files(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    cfg = TrainConfig(**{**SMALL, "checkpoint_every": 2})
    train(cfg, tmp_path / "ref")
    # run until generation 5, as if killed right after the checkpoint at generation 4
    real = search._generation

    def dying(config, evaluator, state, *a, **k):  # type: ignore[no-untyped-def]
        if state.generation == 5:
            raise KeyboardInterrupt
        return real(config, evaluator, state, *a, **k)

    monkeypatch.setattr(search, "_generation", dying)
    with pytest.raises(KeyboardInterrupt):
        train(cfg, tmp_path / "run")
    ckpt = tmp_path / "run.checkpoint.pkl"
    assert load_checkpoint(ckpt, cfg).generation == 4
    monkeypatch.setattr(search, "_generation", real)
    rec = train(cfg, tmp_path / "run")
    assert rec["resumed_from_generation"] == 4 and not ckpt.exists()
    same_run(tmp_path / "ref", tmp_path / "run")


def test_warm_growth_carries_the_search_distribution_over() -> None:
    import numpy as np

    from tree_es.fitness import Evaluator

    cfg = TrainConfig(env="CartPole-v1", leaf="linear", init_depth=1, growth_restart="warm")
    evaluator = Evaluator(cfg.env, {})
    state = search._initial_state(cfg, evaluator)
    for _ in range(5):  # let CMA-ES learn some covariance
        X = state.opt.ask()
        state.opt.tell(X, [float(np.sum(np.asarray(x) ** 2)) for x in X])
    old_cov = state.opt.distribution()
    model = state.model.copy()
    source, group = model.grow(np.random.default_rng(0))
    new_cov = grown_covariance(state.opt.distribution(), source, group)
    kept = np.flatnonzero(group == 0)
    np.testing.assert_array_equal(new_cov[np.ix_(kept, kept)], old_cov[np.ix_(source[kept], source[kept])])
    for g in (1, 2):  # copies carry their source's block and no correlation with the rest
        idx = np.flatnonzero(group == g)
        np.testing.assert_array_equal(new_cov[np.ix_(idx, idx)], old_cov[np.ix_(source[idx], source[idx])])
        assert not new_cov[np.ix_(idx, kept)].any()
    assert np.all(np.linalg.eigvalsh(new_cov) > 0)
    # the grown weights are the old ones plus copies: the function is unchanged
    np.testing.assert_array_equal(model.get_weights(), state.model.get_weights()[source])
    evaluator.close()


def test_obs_scaling_reaches_the_policy(tmp_path: Path) -> None:
    import numpy as np

    from tree_es.modelfile import load_agent

    base = dict(
        env="LunarLander-v3",
        leaf="linear",
        popsize=4,
        episodes=1,
        max_generations=2,
        max_env_steps=0,
        val_episodes=2,
        test_episodes=2,
        seed=1,
    )
    a = train(TrainConfig(**base), tmp_path / "raw")
    b = train(TrainConfig(**base, obs_scaling="bounds"), tmp_path / "scaled")
    assert a["test_mean"] != b["test_mean"]  # same weights stream, different inputs
    agent = load_agent(tmp_path / "scaled" / "tree.json")
    high = agent.adapter.inputs(np.array([[2.5, 2.5, 10, 10, 6.2831855, 10, 1, 1]]))
    np.testing.assert_allclose(high, np.ones((1, 8)), rtol=1e-6)


def test_pruned_tree_returns_exactly_the_test_returns(tmp_path: Path) -> None:
    import numpy as np

    from tree_es.compiled import TreeLayout
    from tree_es.fitness import Evaluator, episode_seeds
    from tree_es.modelfile import load_model
    from tree_es.tree import prune_unvisited

    cfg = TrainConfig(
        env="LunarLander-v3",
        leaf="constant",
        init_depth=3,
        growth="off",
        popsize=6,
        episodes=1,
        max_generations=3,
        max_env_steps=0,
        val_episodes=2,
        test_episodes=6,
        seed=2,
    )
    rec = train(cfg, tmp_path / "run")
    model, meta = load_model(tmp_path / "run" / "tree.json")
    pruned = prune_unvisited(model.tree, meta["visits"])
    assert pruned.n_nodes == rec["n_nodes_pruned"] < model.n_nodes == 15  # some branches never taken
    seeds = episode_seeds(cfg.seed, "test", 0, cfg.test_episodes)
    with Evaluator(cfg.env, {}) as ev:
        full = ev.episodes(model.layout(), model.get_weights()[None], seeds)
        small = ev.episodes(TreeLayout.of(pruned), pruned.get_weights()[None], seeds)
    np.testing.assert_array_equal(full.returns, small.returns)
    np.testing.assert_array_equal(full.lengths, small.lengths)
    assert rec["pruned_returns_identical"] is True


def test_warm_growth_of_a_single_leaf_gives_the_fresh_root_the_mean_variance() -> None:
    from tree_es.models import build_model
    from tree_es.optimizer import CMA

    model = build_model("tree", 2, 1, np.random.default_rng(0), leaf="constant", init_depth=0)
    opt = CMA(model.get_weights(), 0.5, 6, np.random.default_rng(1))
    for _ in range(3):
        X = opt.ask()
        opt.tell(X, np.sum(X**2, axis=1))
    old = opt.distribution()
    assert old is not None
    source, group = model.grow(np.random.default_rng(1))
    cov = grown_covariance(old, source, group)
    fresh = np.flatnonzero(source < 0)
    assert cov is not None and fresh.size == 3  # the new root split: 2 coefficients and a bias
    np.testing.assert_allclose(np.diag(cov)[fresh], np.mean(np.diag(old)), rtol=1e-12)
    assert not cov[np.ix_(fresh, np.flatnonzero(source >= 0))].any()
