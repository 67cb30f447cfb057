"""Train on the fast simulator, test on the reference (issue 11.1)."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

from tree_es import search
from tree_es.config import TrainConfig
from tree_es.search import train

SMALL = dict(env="CartPole-v1", max_env_steps=3000, val_episodes=2, test_episodes=4, seed=3)


def test_without_envpool_training_falls_back_to_gymnasium(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    real = importlib.util.find_spec
    monkeypatch.setattr(
        search.importlib.util, "find_spec", lambda name, *a: None if name == "envpool" else real(name, *a)
    )
    record = train(TrainConfig(**SMALL, backend="envpool"), tmp_path / "run")
    err = capsys.readouterr().err
    assert err.count("envpool is not installed here, training on gymnasium instead") == 1
    assert (record["train_backend"], record["test_backend"]) == ("gymnasium", "gymnasium")
    plain = train(TrainConfig(**SMALL), tmp_path / "plain")
    assert (tmp_path / "run" / "eval.csv").read_bytes() == (tmp_path / "plain" / "eval.csv").read_bytes()
    assert plain["test_mean"] == record["test_mean"]


def test_envpool_trains_and_gymnasium_tests(tmp_path: Path) -> None:
    pytest.importorskip("envpool")
    record = train(TrainConfig(**SMALL, backend="envpool"), tmp_path / "run")
    assert (record["train_backend"], record["test_backend"]) == ("envpool", "gymnasium")
    saved = json.loads((tmp_path / "run" / "run.json").read_text())
    assert saved["test_backend"] == "gymnasium"
    # the test episodes are gymnasium's: re-running the saved tree on gymnasium gives them back
    from tree_es.fitness import Evaluator, episode_seeds
    from tree_es.modelfile import load_model

    model, meta = load_model(tmp_path / "run" / "tree.json")
    with Evaluator("CartPole-v1", {}) as ev:
        ep = ev.episodes(model.layout(), model.get_weights()[None, :], episode_seeds(3, "test", 0, 4))
    assert float(ep.returns[0].mean()) == record["test_mean"]
