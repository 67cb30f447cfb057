"""The adapter between models and Gymnasium spaces."""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Iterator
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from tree_es.config import ConfigError
from tree_es.policy import (
    ALLOW_ENV,
    Adapter,
    SpaceError,
    allow_import,
    allowing,
    check_env_id,
    check_env_kwargs,
    env_spec_info,
    feature_names,
    make_env,
)


def test_observation_scaling_lunar_lander() -> None:
    env = make_env("LunarLander-v3")
    a = Adapter.for_env(env, "LunarLander-v3", scaling="bounds")
    lo, hi = env.observation_space.low, env.observation_space.high
    np.testing.assert_allclose(a.inputs(lo[None]), -np.ones((1, 8)))
    np.testing.assert_allclose(a.inputs(hi[None]), np.ones((1, 8)))
    assert a.feature_names[4] == "angle" and a.action_names[2] == "fire_main"


def test_unbounded_and_absurd_bounds_pass_through() -> None:
    space = gym.spaces.Box(np.array([-2.0, -np.inf, -3.4e38]), np.array([2.0, np.inf, 3.4e38]), dtype=np.float64)
    a = Adapter.for_spaces("X-v0", space, gym.spaces.Discrete(2), scaling="bounds")
    np.testing.assert_array_equal(a.inputs(np.array([[1.0, 123.0, 5e5]])), [[0.5, 123.0, 5e5]])
    raw = Adapter.for_spaces("X-v0", space, gym.spaces.Discrete(2))  # default: no scaling
    np.testing.assert_array_equal(raw.inputs(np.array([[1.0, 123.0, 5e5]])), [[1.0, 123.0, 5e5]])
    assert a.feature_names == ["x0", "x1", "x2"]


def test_actions_discrete_and_box() -> None:
    obs = gym.spaces.Box(-1, 1, (2,))
    d = Adapter.for_spaces("X-v0", obs, gym.spaces.Discrete(3))
    np.testing.assert_array_equal(d.actions(np.array([[0.1, 0.9, -1.0], [2.0, 0.0, 0.0]])), [1, 0])
    box = gym.spaces.Box(np.array([-2.0, 0.0]), np.array([2.0, 1.0]))
    lin = Adapter.for_spaces("X-v0", obs, box, "linear")
    np.testing.assert_array_equal(lin.actions(np.array([[5.0, -1.0]])), [[2.0, 0.0]])
    per = Adapter.for_spaces("X-v0", obs, box, "perceptron")
    np.testing.assert_array_equal(per.actions(np.array([[0.5, 0.25]])), [[0.0, 0.25]])


def test_unsupported_spaces_and_ids() -> None:
    with pytest.raises(SpaceError, match="observation space Discrete"):
        Adapter.for_spaces("FrozenLake-v1", gym.spaces.Discrete(16), gym.spaces.Discrete(4))
    with pytest.raises(SpaceError, match="action space MultiBinary"):
        Adapter.for_spaces("X-v0", gym.spaces.Box(-1, 1, (2,)), gym.spaces.MultiBinary(3))
    with pytest.raises(ConfigError, match="did you mean LunarLander-v3"):
        make_env("LunarLandr-v3")
    with pytest.raises(ConfigError, match="env_kwargs"):
        make_env("CartPole-v1", {"hardcore": True})


def test_env_spec_info() -> None:
    info = env_spec_info("BipedalWalker-v3", {"hardcore": True})
    assert info["reward_threshold"] == 300 and info["n_inputs"] == 24 and not info["discrete"]
    assert env_spec_info("Pendulum-v1")["reward_threshold"] is None
    assert feature_names("Acrobot-v1", 6)[0] == "cos_theta1"


# ---- exact messages and decisions of the env checks (mutation survivors, issue 16) ----------------
class _OpenEnv(gym.Env):
    """A test env registered with a callable entry point and open-ended keyword arguments."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (2,))
    action_space = gym.spaces.Discrete(2)

    def __init__(self, size: int | None = None, fail: str = "", render_mode: str | None = None, **extra: object):
        if extra:
            raise TypeError(f"unexpected keyword arguments: {', '.join(extra)}")
        if fail == "dependency":
            raise gym.error.DependencyNotInstalled("box2d is not installed")
        if fail == "silent":
            raise ValueError()
        if fail == "long":
            raise ValueError("x" * 300)
        self.render_mode = render_mode


@pytest.fixture(scope="module")
def open_env() -> Iterator[str]:
    """`TreeEsTest/Open-v0` (spec kwargs size=3 over a constructor default of None) and
    `TreeEsTest/Broken-v0` (its spec kwargs make the constructor fail without a message)."""
    gym.register(id="TreeEsTest/Open-v0", entry_point=_OpenEnv, kwargs={"size": 3})
    gym.register(id="TreeEsTest/Broken-v0", entry_point=_OpenEnv, kwargs={"fail": "silent"})
    yield "TreeEsTest/Open-v0"
    del gym.registry["TreeEsTest/Open-v0"], gym.registry["TreeEsTest/Broken-v0"]


@pytest.mark.parametrize(
    "env_id, message",
    [
        ("  ", "env: expected a Gymnasium id such as 'CartPole-v1', got '  '"),
        (5, "env: expected a Gymnasium id such as 'CartPole-v1', got 5"),
        ("json:Foo-v0", "env: 'json:Foo-v0' is not a registered Gymnasium id after importing 'json' (NameNotFound)"),
        ("Zzzzqqqq-v0", "env: 'Zzzzqqqq-v0' is not a registered Gymnasium id (NameNotFound)"),  # no close id: no hint
        (
            "CartPole-v2",  # three suggestions, not four (phys2d/CartPole-v0 is the fourth closest)
            "env: 'CartPole-v2' is not a registered Gymnasium id (VersionNotFound); "
            "did you mean CartPole-v1, CartPole-v0, phys2d/CartPole-v1?",
        ),
        (
            "no_such_module_xyz:Env-v0",
            "env: cannot import module 'no_such_module_xyz' of 'no_such_module_xyz:Env-v0' "
            "(ModuleNotFoundError: No module named 'no_such_module_xyz'); is it installed or on PYTHONPATH?",
        ),
    ],
)
def test_check_env_id_messages(env_id: object, message: str) -> None:
    with pytest.raises(ConfigError) as err, allowing(["json", "no_such_module_xyz"]):
        check_env_id(env_id)  # type: ignore[arg-type]
    assert str(err.value) == message


def test_check_env_id_imports_the_module_first(open_env: str) -> None:
    with allowing(["json"]):
        assert check_env_id("json:CartPole-v1").id == "CartPole-v1"
    assert check_env_id(open_env).entry_point is _OpenEnv


def test_a_module_is_imported_only_when_allowed(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """An env id names data: its module is imported only if allowed, and a module that exits
    while it is imported is an error, not a silent exit."""
    (tmp_path / "marker_env.py").write_text("import pathlib\npathlib.Path('imported').write_text('x')\n")
    (tmp_path / "exit_env.py").write_text("import sys\nsys.exit(0)\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv(ALLOW_ENV, raising=False)
    with pytest.raises(ConfigError, match="pass --allow-import marker_env"):
        check_env_id("marker_env:CartPole-v1")
    assert not (tmp_path / "imported").exists()
    with allowing(["marker_env"]):
        assert check_env_id("marker_env:CartPole-v1").id == "CartPole-v1"
    assert (tmp_path / "imported").exists() and ALLOW_ENV not in os.environ
    with (
        pytest.raises(ConfigError, match=r"cannot import module 'exit_env' .*\(SystemExit: 0\)"),
        allowing(["exit_env"]),
    ):
        check_env_id("exit_env:CartPole-v1")
    with pytest.raises(ConfigError, match="not a module name"):
        allow_import(["os; rm"])


@pytest.mark.parametrize(
    "env_id, kwargs, message",
    [
        ("CartPole-v1", [1], "env_kwargs: expected a JSON object, got [1]"),
        (
            "CartPole-v1",  # render_mode is not among the names offered
            {"hardcore": True},
            "env_kwargs: CartPole-v1 does not accept 'hardcore' (its keyword arguments: sutton_barto_reward)",
        ),
        ("CartPole-v1", {"render_mode": "human"}, "env_kwargs: render_mode is set by tree-es, not by env_kwargs"),
        (
            "BipedalWalker-v3",
            {"hardcore": 1},
            "env_kwargs: hardcore=1 for BipedalWalker-v3 must be true or false like its default false",
        ),
        (
            "TreeEsTest/Open-v0",  # the default of the spec's kwargs, over the constructor's None
            {"size": "big"},
            'env_kwargs: size="big" for TreeEsTest/Open-v0 must be an integer like its default 3',
        ),
    ],
)
def test_check_env_kwargs_messages(open_env: str, env_id: str, kwargs: object, message: str) -> None:
    with pytest.raises(ConfigError) as err:
        check_env_kwargs(env_id, kwargs)  # type: ignore[arg-type]
    assert str(err.value) == message


def test_check_env_kwargs_accepts_any_name_of_an_open_ended_constructor(open_env: str) -> None:
    assert check_env_kwargs(open_env, {"colour": "red", "size": 4}) is None


@pytest.mark.parametrize(
    "env_id, kwargs, message",
    [
        (
            "TreeEsTest/Open-v0",
            {"colour": "red"},
            "env_kwargs: TreeEsTest/Open-v0 does not accept {'colour': 'red'} (unexpected keyword arguments: colour "
            "was raised from the environment creator for TreeEsTest/Open-v0 with kwargs ({'size': 3, 'colour': 'red'}))",
        ),
        (
            "TreeEsTest/Open-v0",
            {"fail": "dependency"},
            "env: TreeEsTest/Open-v0 needs an extra dependency: box2d is not installed",
        ),
        (
            "TreeEsTest/Open-v0",
            {"fail": "silent"},
            'env_kwargs: making TreeEsTest/Open-v0 with env_kwargs {"fail": "silent"} failed (ValueError: no message)',
        ),
        (
            "TreeEsTest/Open-v0",  # the first line, cut at 200 characters
            {"fail": "long"},
            'env_kwargs: making TreeEsTest/Open-v0 with env_kwargs {"fail": "long"} failed (ValueError: '
            + "x" * 200
            + ")",
        ),
        ("TreeEsTest/Broken-v0", None, "env: making TreeEsTest/Broken-v0 failed (ValueError: no message)"),
    ],
)
def test_make_env_failures_name_the_env_and_the_cause(
    open_env: str, env_id: str, kwargs: dict | None, message: str
) -> None:
    with pytest.raises(ConfigError) as err:
        make_env(env_id, kwargs)
    assert str(err.value) == message


def test_make_env_passes_render_mode_and_applies_wrappers() -> None:
    env = make_env("CartPole-v1", render_mode="rgb_array", wrappers=["TimeAwareObservation"])
    assert env.render_mode == "rgb_array" and isinstance(env, gym.wrappers.TimeAwareObservation)
    assert env.observation_space.shape == (5,)
    assert make_env("CartPole-v1").render_mode is None
    with pytest.raises(ConfigError) as err:
        make_env("CartPole-v1", wrappers=["NoSuchWrapper"])
    assert str(err.value) == "wrappers: gymnasium.wrappers has no 'NoSuchWrapper'"
    with pytest.raises(ConfigError) as err:
        make_env("CartPole-v1", wrappers=["GrayscaleObservation"])
    assert str(err.value) == (
        "wrappers: GrayscaleObservation cannot wrap CartPole-v1's observations "
        "(ValueError: GrayscaleObservation requires an image with 3 channels, got shape (4,))"
    )


def test_env_spec_info_builds_the_env_as_configured() -> None:
    assert env_spec_info("CartPole-v1", wrappers=["TimeAwareObservation"])["n_inputs"] == 5
    with pytest.raises(ConfigError, match=r"^env_kwargs: making LunarLander-v3 with env_kwargs \{\"gravity\": 5.0\}"):
        env_spec_info("LunarLander-v3", {"gravity": 5.0})
    with pytest.raises(SpaceError, match=r"^FrozenLake-v1: observation space Discrete\(16\) is not supported"):
        env_spec_info("FrozenLake-v1")


def test_family_drops_the_namespace() -> None:
    assert feature_names("ns/CartPole-v1", 4) == [
        "cart_position",
        "cart_velocity",
        "pole_angle",
        "pole_angular_velocity",
    ]


_FLATTEN = " (for Dict or Tuple observations set wrappers to FlattenObservation)"


@pytest.mark.parametrize(
    "obs, act, scaling, error, message",
    [
        (
            gym.spaces.Box(-1, 1, (2,)),
            gym.spaces.Discrete(2),
            "minmax",
            ConfigError,
            "obs_scaling: 'minmax' is not one of none, bounds",
        ),
        (
            gym.spaces.Box(-1, 1, (2, 3)),
            gym.spaces.Discrete(2),
            "none",
            SpaceError,
            "X-v0: observation space Box(-1.0, 1.0, (2, 3), float32) is not supported; tree-es needs a 1-D Box"
            + _FLATTEN,
        ),
        (
            gym.spaces.Discrete(3),
            gym.spaces.Discrete(2),
            "none",
            SpaceError,
            "X-v0: observation space Discrete(3) is not supported; tree-es needs a 1-D Box" + _FLATTEN,
        ),
        (
            gym.spaces.Box(-1, 1, (2,)),
            gym.spaces.Box(np.array([-np.inf]), np.array([1.0])),  # only one bound infinite
            "none",
            SpaceError,
            "X-v0: action space Box(-inf, 1.0, (1,), float32) has infinite bounds",
        ),
    ],
)
def test_for_spaces_messages(obs: gym.Space, act: gym.Space, scaling: str, error: type, message: str) -> None:
    with pytest.raises(error) as err:
        Adapter.for_spaces("X-v0", obs, act, scaling=scaling)
    assert str(err.value) == message


def test_for_spaces_bounds_in_float64_and_unscaled_dimensions_mid_0_half_1() -> None:
    lo, hi = np.float32(0.1), np.float32(0.7)
    box = gym.spaces.Box(np.array([lo, -5000, 1.0, -np.inf]), np.array([hi, 5000, 1.0, 1.0]), dtype=np.float32)
    a = Adapter.for_spaces("X-v0", box, gym.spaces.Box(np.array([lo]), np.array([hi])), "perceptron", "bounds")
    assert a.env_id == "X-v0" and a.rescale
    # a width of exactly MAX_SCALED_WIDTH is scaled, a width of 0 is not (it would divide by 0)
    assert a.obs_scaled.dtype == bool and a.obs_scaled.tolist() == [True, True, False, False]
    mid, half = (np.float64(lo) + np.float64(hi)) / 2, (np.float64(hi) - np.float64(lo)) / 2
    assert a.obs_mid.dtype == a.obs_half.dtype == a.act_low.dtype == a.act_high.dtype == np.float64
    assert a.obs_mid.tolist() == [mid, 0.0, 0.0, 0.0] and a.obs_half.tolist() == [half, 5000.0, 1.0, 1.0]
    assert a.act_low.tolist() == [np.float64(lo)] and a.act_high.tolist() == [np.float64(hi)]
    raw = Adapter.for_spaces("X-v0", box, gym.spaces.Discrete(2))
    assert raw.obs_scaled.dtype == bool and raw.obs_scaled.tolist() == [False] * 4
    assert raw.obs_mid.tolist() == [0.0] * 4 and raw.obs_half.tolist() == [1.0] * 4


def test_for_spaces_overflowing_bounds_raise_no_warning() -> None:
    big = np.finfo(np.float64).max
    # width nan (-inf - -inf), width overflow, mid nan (-inf + inf), mid overflow (1e308 + 1.7e308)
    box = gym.spaces.Box(
        np.array([-np.inf, -big, -np.inf, 1e308]), np.array([-np.inf, big, np.inf, 1.7e308]), dtype=np.float64
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        a = Adapter.for_spaces("X-v0", box, gym.spaces.Discrete(2), scaling="bounds")
    assert a.obs_scaled.tolist() == [False] * 4


def test_for_env_passes_the_leaf() -> None:
    env = make_env("Pendulum-v1")
    assert Adapter.for_env(env, "Pendulum-v1", leaf="perceptron").rescale
    assert not Adapter.for_env(env, "Pendulum-v1").rescale
    env.close()


@pytest.mark.parametrize(
    "env_id, kwargs, ok",
    [
        ("BipedalWalker-v3", {"hardcore": True}, True),
        ("BipedalWalker-v3", {"hardcore": 1}, False),  # a bool default takes only true/false
        ("BipedalWalker-v3", {"hardcore": "false"}, False),
        ("MountainCarContinuous-v0", {"goal_velocity": 1}, True),  # an int default
        ("MountainCarContinuous-v0", {"goal_velocity": True}, False),  # a bool is not an integer
        ("LunarLander-v3", {"gravity": -5}, True),  # a float default takes ints and floats
        ("LunarLander-v3", {"gravity": -5.5}, True),
        ("LunarLander-v3", {"gravity": True}, False),
        ("LunarLander-v3", {"gravity": math.nan}, False),
        ("LunarLander-v3", {"gravity": math.inf}, False),
        ("LunarLander-v3", {"gravity": "x"}, False),
    ],
)
def test_env_kwargs_types_follow_the_defaults(env_id: str, kwargs: dict, ok: bool) -> None:
    if ok:
        check_env_kwargs(env_id, kwargs)
    else:
        (key,) = kwargs
        with pytest.raises(ConfigError, match=f"env_kwargs: {key}=.* for {env_id} must be "):
            check_env_kwargs(env_id, kwargs)


def test_an_env_refusing_its_kwargs_is_named_with_the_first_line_of_its_error() -> None:
    from tree_es.policy import make_env

    with pytest.raises(ConfigError) as err:
        make_env("LunarLander-v3", {"gravity": 5.0})
    assert str(err.value) == (
        'env_kwargs: making LunarLander-v3 with env_kwargs {"gravity": 5.0} failed '
        "(AssertionError: gravity (current value: 5.0) must be between -12 and 0)"
    )


def test_env_family_names_and_thresholds() -> None:
    from tree_es.policy import action_names, env_spec_info, feature_names, solve_threshold

    assert feature_names("gymnasium.envs.box2d:LunarLander-v3", 8)[4] == "angle"  # module:Env-v0 ids too
    assert feature_names("ALE/Whatever-v5", 2) == ["x0", "x1"]
    assert action_names("LunarLanderContinuous-v3", 2) == ["main_throttle", "lateral_throttle"]
    assert action_names("CartPole-v1", 3) == ["a0", "a1", "a2"]  # a known family of another size
    assert solve_threshold("CartPole-v1", math.nan) == 475.0
    assert solve_threshold("CartPole-v1", 100) == 100.0 and isinstance(solve_threshold("CartPole-v1", 100), float)
    assert math.isnan(solve_threshold("Pendulum-v1", math.nan))
    assert env_spec_info("LunarLander-v3") == {
        "env": "LunarLander-v3",
        "reward_threshold": 200.0,
        "max_episode_steps": 1000,
        "n_inputs": 8,
        "n_outputs": 4,
        "discrete": True,
    }
    info = env_spec_info("Pendulum-v1")
    assert (info["reward_threshold"], info["max_episode_steps"], info["n_outputs"], info["discrete"]) == (
        None,
        200,
        1,
        False,
    )
