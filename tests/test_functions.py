"""Exact-value tests of the node functions (thesis 2.3.2)."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from tree_es.functions import FUNCTIONS, Constant, Linear, Perceptron, function_from_dict, make_function, sigmoid


def test_registry_names() -> None:
    assert list(FUNCTIONS) == ["constant", "linear", "perceptron"]
    assert FUNCTIONS["linear"] is Linear


def test_constant_returns_weights_and_counts() -> None:
    f = Constant(3, 2, np.array([0.25, -1.5]))
    assert f.n_weights == 2
    out = f(np.array([9.0, 9.0, 9.0]))
    np.testing.assert_array_equal(out, [0.25, -1.5])
    f(np.zeros(3))
    assert f.activations == 2


def test_linear_has_bias_last() -> None:
    # W = [[1, 2, 3 | 0.5], [-1, 0, 1 | -2]]
    f = Linear(3, 2, np.array([1, 2, 3, 0.5, -1, 0, 1, -2], dtype=float))
    assert f.n_weights == 8
    out = f(np.array([1.0, -1.0, 2.0]))
    np.testing.assert_array_equal(out, [1 - 2 + 6 + 0.5, -1 + 0 + 2 - 2])
    assert f.activations == 1


def test_perceptron_is_sigmoid_of_linear() -> None:
    f = Perceptron(2, 1, np.array([1.0, 1.0, 0.0]))
    assert f(np.array([0.0, 0.0]))[0] == 0.5
    assert f(np.array([1.0, 1.0]))[0] == pytest.approx(1 / (1 + math.exp(-2)), rel=0, abs=1e-15)
    assert Perceptron.output_range == (0.0, 1.0)
    assert sigmoid(np.array([-1000.0]))[0] == 0.0


def test_weight_count_and_errors() -> None:
    assert Linear.weight_count(8, 4) == 36
    assert Constant.weight_count(8, 4) == 4
    with pytest.raises(ValueError, match="expected 3 weights"):
        Linear(2, 1, np.zeros(4))
    with pytest.raises(ValueError, match="known: constant, linear, perceptron"):
        make_function("relu", 2, 1)


@pytest.mark.parametrize("name", list(FUNCTIONS))
def test_round_trip_and_copy(name: str) -> None:
    rng = np.random.default_rng(0)
    f = make_function(name, 4, 3)
    f.weights = rng.normal(size=f.n_weights)
    g = function_from_dict(f.to_dict())
    x = rng.normal(size=4)
    np.testing.assert_array_equal(f.forward(x), g.forward(x))
    f(x)
    c = f.copy()
    np.testing.assert_array_equal(c.weights, f.weights)
    assert not np.shares_memory(c.weights, f.weights)  # a copy is independent
    assert c.activations == 0 and f.activations == 1  # with a fresh count
    assert f.input_range == (-math.inf, math.inf)


# ---- size bounds, copies keep the input range, no overflow warning (mutation survivors) ----------
def test_sizes_zero_inputs_allowed_negative_inputs_or_no_outputs_refused() -> None:
    assert Constant(0, 1).n_weights == 1 and Linear(0, 1).n_weights == 1  # a bias only
    np.testing.assert_array_equal(Linear(0, 1, np.array([2.5]))(np.zeros(0)), [2.5])
    for n_in, n_out in ((-1, 1), (2, 0)):
        with pytest.raises(ValueError, match=r"^linear: need n_inputs >= 0 and n_outputs >= 1$"):
            Linear(n_in, n_out)


def test_copy_keeps_the_input_range() -> None:
    f = Linear(2, 1, np.array([1.0, 2.0, 3.0]), input_range=(-1, 2))
    assert f.copy().input_range == (-1.0, 2.0)


def test_sigmoid_saturates_without_an_overflow_warning() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        np.testing.assert_array_equal(sigmoid(np.array([-1000.0, 1000.0])), [0.0, 1.0])
