"""Running normalization folded into the weights (tree_es.normalize.fold): the folded weights
read raw observations exactly as the standardized model reads (x - mean) / std."""

from __future__ import annotations

import numpy as np
import pytest

from tree_es.models import batched, build_model
from tree_es.normalize import MIN_STD, RunningStats, fold

D, OUT = 5, 3

MODELS = [
    ("tree", "linear", 2),
    ("tree", "perceptron", 2),
    ("tree", "constant", 3),  # only the splits read the observation
    ("tree", "linear", 0),  # one linear leaf: the linear baseline's shape
    ("mlp", "linear", 0),  # the first layer reads it
]


def margin(layout: object, W: np.ndarray, Z: np.ndarray) -> np.ndarray:
    """Rows of Z whose every split value is clear of 0 (a tie may route either way after rounding)."""
    left = getattr(layout, "left", None)
    if left is None:
        return np.ones(len(Z), dtype=bool)
    ok = np.ones(len(Z), dtype=bool)
    for i, child in enumerate(left):
        if child >= 0:
            off = layout.offsets[i]  # type: ignore[attr-defined]
            w = W[0, off : off + D + 1]
            ok &= np.abs(Z @ w[:D] + w[D]) > 1e-6
    return ok


@pytest.mark.parametrize(("kind", "leaf", "depth"), MODELS)
@pytest.mark.parametrize("seed", range(8))
def test_folded_weights_on_raw_observations_equal_the_standardized_model(
    kind: str, leaf: str, depth: int, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    model = build_model(kind, D, OUT, rng, leaf=leaf, init_depth=depth, hidden=(4,), init_scale=1.0)
    layout = model.layout()
    W = rng.normal(size=(1, model.n_weights))
    mean = rng.normal(scale=3.0, size=D)
    std = np.exp(rng.normal(scale=1.0, size=D))  # far from 1, so std and variance differ
    X = mean + std * rng.normal(size=(400, D))
    Z = (X - mean) / std
    rows = np.repeat(W, len(X), axis=0)  # a batched model takes one observation per individual
    raw = batched(layout, fold(layout, rows, mean, std)).forward(X)
    standardized = batched(layout, rows).forward(Z)
    ok = margin(layout, W, Z)
    assert ok.mean() > 0.9
    np.testing.assert_allclose(raw[ok], standardized[ok], rtol=1e-9, atol=1e-9)


def test_fold_leaves_constants_and_identity_statistics_alone() -> None:
    rng = np.random.default_rng(0)
    model = build_model("tree", D, OUT, rng, leaf="constant", init_depth=1)
    W = rng.normal(size=(2, model.n_weights))
    np.testing.assert_array_equal(fold(model.layout(), W, np.zeros(D), np.ones(D)), W)
    folded = fold(model.layout(), W, rng.normal(size=D), np.full(D, 2.0))
    leaves = [i for i, c in enumerate(model.layout().left) if c < 0]
    for i in leaves:  # constant leaves do not read the observation
        off = model.layout().offsets[i]
        np.testing.assert_array_equal(folded[:, off : off + OUT], W[:, off : off + OUT])


def test_running_stats_are_the_population_moments_with_tiny_deviations_set_to_one() -> None:
    rng = np.random.default_rng(1)
    X = rng.normal(loc=2.0, scale=3.0, size=(1000, 3))
    X[:, 2] = 7.0  # a constant dimension
    stats = RunningStats(3)
    stats.update(500, X[:500].sum(0), (X[:500] ** 2).sum(0))
    stats.update(500, X[500:].sum(0), (X[500:] ** 2).sum(0))
    np.testing.assert_allclose(stats.mean, X.mean(0), rtol=1e-12)
    np.testing.assert_allclose(stats.std[:2], X[:, :2].std(0), rtol=1e-9)
    assert stats.std[2] == 1.0 and MIN_STD > 0
