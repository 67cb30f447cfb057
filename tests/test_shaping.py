"""Training episodes that teach walking (fitness.shaping, runners.episodes.Shaping): falls
re-priced and episodes ended when the hull stops moving forward, in training only; the
distances and falls of watched episodes; validation and test episodes never shaped."""

from __future__ import annotations

import importlib.util
import math

import gymnasium as gym
import numpy as np
import pytest

from tree_es.config import COURSE, FALL_REWARD, ConfigError, TrainConfig
from tree_es.fitness import Evaluator, shaping
from tree_es.models import build_model
from tree_es.runners import Shaping

STAND = [1.0, 0.0, -1.0, 0.0]  # a constant action that stands for the whole 1,600 steps (seed 4)
FALL = [0.0, 0.0, 0.0, 0.0]  # falls at step 119 (seed 4)


def constant(action: list[float]) -> tuple:
    """A one-leaf tree whose constant leaf is `action`."""
    model = build_model("tree", 24, 4, np.random.default_rng(0), leaf="constant", init_depth=0)
    model.set_weights(np.asarray(action, dtype=float))
    return model.layout(), model.get_weights()[None, :]


def replay(action: list[float], seed: int) -> tuple[list[float], list[np.ndarray]]:
    env = gym.make("BipedalWalker-v3")
    obs, rewards = [], []
    env.reset(seed=seed)
    while True:
        o, r, term, trunc, _ = env.step(np.asarray(action, dtype=np.float32))
        obs.append(np.asarray(o, dtype=np.float64))
        rewards.append(float(r))
        if term or trunc:
            return rewards, obs


def progress_end(obs: list[np.ndarray], steps: int, margin: float = 0.5) -> int | None:
    """The reference rule: the step at which the hull has not passed its furthest point by
    `margin` for `steps` steps."""
    dist = far = 0.0
    since = 0
    for t, o in enumerate(obs, start=1):
        dist += o[2]
        if dist > far + margin:
            far, since = dist, 0
        else:
            since += 1
        if since >= steps:
            return t
    return None


@pytest.fixture(scope="module")
def gym_eval() -> Evaluator:
    ev = Evaluator("BipedalWalker-v3", {}, 0, "gymnasium")
    yield ev
    ev.close()


def test_an_episode_that_stops_moving_forward_ends_there(gym_eval: Evaluator) -> None:
    rewards, obs = replay(STAND, 4)
    assert len(rewards) == 1600
    end = progress_end(obs, 100)
    assert end is not None and end < 1600
    layout, W = constant(STAND)
    ep = gym_eval.episodes(layout, W, np.array([4]), shaping=Shaping(2, FALL_REWARD, progress_steps=100))
    assert int(ep.lengths[0, 0]) == end
    expected = np.zeros(1)
    for r in rewards[:end]:
        expected += r  # the lockstep's own order of additions
    assert ep.returns[0, 0] == expected[0]
    assert ep.distance is not None and ep.distance[0, 0] == pytest.approx(sum(o[2] for o in obs[:end]), abs=1e-9)
    assert ep.fell is not None and not ep.fell[0, 0]


def test_a_fall_is_repriced_and_recorded(gym_eval: Evaluator) -> None:
    rewards, _ = replay(FALL, 4)
    assert rewards[-1] == FALL_REWARD and len(rewards) == 119
    layout, W = constant(FALL)
    seeds = np.array([4])
    plain = gym_eval.episodes(layout, W, seeds)
    watched = gym_eval.episodes(layout, W, seeds, shaping=Shaping(2, FALL_REWARD))
    shaped = gym_eval.episodes(layout, W, seeds, shaping=Shaping(2, FALL_REWARD, fall_penalty=-5.0))
    np.testing.assert_array_equal(watched.returns, plain.returns)  # watching changes nothing
    np.testing.assert_array_equal(watched.lengths, plain.lengths)
    assert shaped.returns[0, 0] == pytest.approx(plain.returns[0, 0] + 95.0, abs=1e-9)
    assert watched.fell is not None and shaped.fell is not None and watched.fell[0, 0] and shaped.fell[0, 0]


def test_only_training_is_shaped_and_only_walkers_are_watched() -> None:
    cfg = TrainConfig(env="BipedalWalker-v3", fall_penalty=0.0, progress_steps=200)
    train, test = shaping(cfg, training=True), shaping(cfg, training=False)
    assert train == Shaping(2, FALL_REWARD, 0.0, 200)
    # fields one by one: from Python 3.13 a dataclass's == compares nan fields with ==, never equal
    assert (test.velocity, test.fall_reward, test.progress_steps) == (2, FALL_REWARD, 0)
    assert math.isnan(test.fall_penalty)
    assert shaping(TrainConfig(env="BipedalWalker-v3"), training=True) is None  # the compiled step
    assert shaping(TrainConfig(env="CartPole-v1"), training=False) is None
    with pytest.raises(ConfigError, match="only for BipedalWalker-v3, BipedalWalkerHardcore-v3, not CartPole-v1"):
        TrainConfig(env="CartPole-v1", progress_steps=10)


def test_the_course_is_the_distance_to_the_finish_line() -> None:
    # the finish line is (TERRAIN_LENGTH - TERRAIN_GRASS) * TERRAIN_STEP, the start
    # TERRAIN_STARTPAD * TERRAIN_STEP / 2, in world units; 6 observation units each
    from gymnasium.envs.box2d import bipedal_walker as bw

    world = (bw.TERRAIN_LENGTH - bw.TERRAIN_GRASS) * bw.TERRAIN_STEP - bw.TERRAIN_STARTPAD * bw.TERRAIN_STEP / 2
    assert COURSE == pytest.approx(world * 6)


@pytest.mark.skipif(importlib.util.find_spec("envpool") is None, reason="envpool not installed")
def test_envpool_shaping_does_not_depend_on_workers() -> None:
    layout, W = constant(STAND)
    W = np.vstack([W, constant(FALL)[1]])
    seeds = np.array([4, 8, 12])
    sh = Shaping(2, FALL_REWARD, fall_penalty=-5.0, progress_steps=100)
    got = []
    for workers in (1, 2):
        with Evaluator("BipedalWalker-v3", {}, 0, "envpool", workers) as ev:
            got.append(ev.episodes(layout, W, seeds, shaping=sh))
    a, b = got
    np.testing.assert_array_equal(a.returns, b.returns)
    np.testing.assert_array_equal(a.lengths, b.lengths)
    np.testing.assert_array_equal(a.distance, b.distance)
    assert (a.lengths < 1600).all()
