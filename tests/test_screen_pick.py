"""tools/screen_pick.py applies the walker screen's written pick rule (docs/decisions.md, "The
walker screen, second part"): highest test mean; within 20 points fewer mechanisms, then the
arm's own step size, then the higher score."""

import math
from pathlib import Path

import pytest

from tree_es.config import TrainConfig
from tree_es.experiments import Experiment

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def screen(monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT / "tools"))
    import screen_pick

    return screen_pick


def _variant(name: str, **kw) -> Experiment:
    config = TrainConfig(env="BipedalWalker-v3", model="linear", **kw)
    return Experiment(name, 1, config, 1, "t.tsv", 2000, "model")


SHAPE = {"fall_penalty": 0.0, "progress_steps": 200}


def test_mechanisms_are_counted_from_the_settings(screen):
    assert screen.mechanisms(_variant("base")) == 0
    assert screen.mechanisms(_variant("shape", **SHAPE)) == 1
    assert screen.mechanisms(_variant("fall", fall_penalty=-50.0)) == 1
    assert screen.mechanisms(_variant("sep", diagonal=-1, **SHAPE)) == 2
    assert screen.mechanisms(_variant("ipop", restarts="ipop", restart_patience=100, **SHAPE)) == 2
    assert screen.mechanisms(_variant("sigma", sigma0=0.5, **SHAPE)) == 1
    assert math.isnan(_variant("base").config.fall_penalty)


def test_the_pick_prefers_fewer_mechanisms_within_the_tie_then_the_own_step_size(screen):
    base, shape = _variant("base", sigma0=0.1), _variant("shape", sigma0=0.1, **SHAPE)
    sep, other = _variant("sep", sigma0=0.1, diagonal=-1, **SHAPE), _variant("other", sigma0=0.5, **SHAPE)
    # the best by far wins whatever it turns on
    assert screen.pick([(base, 0.0), (sep, 300.0), (shape, 250.0)], 0.1, 20.0)[0] is sep
    # within 20 points: fewer mechanisms
    assert screen.pick([(base, 0.0), (sep, 300.0), (shape, 281.0)], 0.1, 20.0)[0] is shape
    # as many mechanisms: the arm's own step size, even a little behind
    assert screen.pick([(other, 300.0), (shape, 290.0)], 0.1, 20.0)[0] is shape
    # then the higher score
    fall = _variant("fall", sigma0=0.1, fall_penalty=-50.0, progress_steps=200)
    assert screen.pick([(fall, 287.0), (shape, 303.0)], 0.1, 20.0)[0] is shape
