"""The optimizer interface (tree_es.optimizer): pycma's own defaults, the options a config sets,
and the restart schedules; and the search's restarts through it."""

from __future__ import annotations

import math
import warnings

import cma
import numpy as np
import pytest

from tree_es.optimizer import ALWAYS, CMA, Restarts, Settings, default_popsize


def plain(x0: np.ndarray, sigma: float, popsize: int, seed: int) -> cma.CMAEvolutionStrategy:
    """pycma as a user would start it, with the same sampler stream as `CMA`."""
    rng = np.random.default_rng(seed)
    opts = {"randn": lambda *shape: rng.standard_normal(shape), "seed": math.nan, "verbose": -9}
    return cma.CMAEvolutionStrategy(x0, sigma, {**opts, "popsize": popsize, "verb_log": 0, "verb_disp": 0})


@pytest.mark.parametrize("n", range(1, 101))
def test_default_population_is_pycmas_own(n: int) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # pycma warns about one-dimensional problems
        es = cma.CMAEvolutionStrategy(np.zeros(n), 1.0, {"verbose": -9})
    assert default_popsize(n) == es.popsize
    assert Settings().population(n) == es.popsize and Settings(popsize=7).population(n) == 7


def sphere(X: np.ndarray) -> np.ndarray:
    return np.sum((X - 0.3) ** 2, axis=1)


def test_default_settings_are_plain_pycma_bit_for_bit() -> None:
    x0 = np.linspace(-1, 1, 9)
    ours, theirs = CMA(x0, 0.4, 10, np.random.default_rng(5)), plain(x0, 0.4, 10, 5)
    for _ in range(15):
        X, Y = ours.ask(), np.asarray(theirs.ask())
        np.testing.assert_array_equal(X, Y)
        ours.tell(X, sphere(X))
        theirs.tell(list(Y), list(sphere(Y)))
    np.testing.assert_array_equal(ours.mean, theirs.mean)
    assert ours.sigma == theirs.sigma and ours.popsize == 10
    np.testing.assert_array_equal(ours.distribution(), theirs.sigma**2 * theirs.sm.C)


def test_a_copy_replays_the_same_population() -> None:
    opt = CMA(np.zeros(4), 0.5, 6, np.random.default_rng(1))
    twin = opt.copy()
    np.testing.assert_array_equal(opt.ask(), twin.ask())


def run(opt: CMA, generations: int) -> CMA:
    for _ in range(generations):
        X = opt.ask()
        opt.tell(X, sphere(X) + 5 * X[:, 0] * X[:, 1])  # correlated: a full covariance learns it
    return opt


def test_separable_throughout_keeps_a_diagonal_distribution() -> None:
    opt = run(CMA(np.zeros(5), 0.5, 8, np.random.default_rng(2), Settings(diagonal=ALWAYS)), 30)
    cov = opt.distribution()
    assert cov is not None and cov.shape == (5, 5)
    np.testing.assert_array_equal(cov, np.diag(np.diag(cov)))
    assert not np.allclose(np.diag(cov), cov[0, 0])  # the variances did adapt, one per weight


def test_separable_for_the_first_generations_then_full() -> None:
    opt = CMA(np.zeros(5), 0.5, 8, np.random.default_rng(2), Settings(diagonal=10))
    cov = run(opt, 10).distribution()
    assert cov is not None and np.count_nonzero(cov - np.diag(np.diag(cov))) == 0
    cov = run(opt, 10).distribution()
    assert cov is not None and np.count_nonzero(cov - np.diag(np.diag(cov))) > 0


def test_a_separable_start_takes_the_old_variances() -> None:
    cov = np.diag([0.5, 2.0, 1.0])
    opt = CMA(np.zeros(3), 0.1, 6, np.random.default_rng(0), Settings(diagonal=ALWAYS), covariance=cov)
    np.testing.assert_allclose(opt.distribution(), 0.1**2 * cov, rtol=1e-12)


def test_a_full_start_takes_the_given_covariance() -> None:
    cov = np.array([[1.0, 0.5], [0.5, 2.0]])
    opt = CMA(np.zeros(2), 0.3, 6, np.random.default_rng(0), covariance=cov)
    np.testing.assert_allclose(opt.distribution(), 0.3**2 * cov, rtol=1e-12)


def test_mirrored_sampling_reflects_half_the_population_through_the_mean() -> None:
    opt = run(CMA(np.full(4, 0.2), 0.5, 8, np.random.default_rng(3), Settings(mirrored=True)), 3)
    X, m = opt.ask(), opt.mean
    pairs = sorted(np.round(np.abs(X - m).sum(1), 12).tolist())
    assert pairs[0::2] == pairs[1::2]  # every |x - m| occurs twice: x and its mirror 2m - x
    mirrored = {tuple(np.round(2 * m - x, 10)) for x in X}
    assert len(mirrored & {tuple(np.round(x, 10)) for x in X}) == 8


def test_ipop_doubles_the_population_at_every_restart() -> None:
    sched, settings, rng = Restarts("ipop"), Settings(), np.random.default_rng(0)
    base = default_popsize(50)
    assert sched.population(settings, 50) == base
    got = [sched.next(settings, 50, 0.5, rng) for _ in range(3)]
    assert got == [(2 * base, 0.5), (4 * base, 0.5), (8 * base, 0.5)]
    assert sched.population(settings, 50) == 8 * base  # a growth keeps the regime


def test_none_keeps_the_population_and_step_size() -> None:
    sched = Restarts("none")
    assert sched.next(Settings(popsize=24), 100, 0.5, np.random.default_rng(0)) == (24, 0.5)
    assert sched.next(Settings(), 100, 0.5, np.random.default_rng(0)) == (default_popsize(100), 0.5)


def test_bipop_alternates_large_and_small_populations_by_their_budgets() -> None:
    sched, settings, rng = Restarts("bipop"), Settings(popsize=10), np.random.default_rng(4)
    sched.spend(1000)  # the first start counts as large
    assert sched.next(settings, 30, 0.5, rng) == (20, 0.5)  # first restart: large
    sched.spend(2000)
    pop, sigma = sched.next(settings, 30, 0.5, rng)  # small has used less: small
    assert sched.regime == "small" and 2 <= pop <= 10 and 0.005 <= sigma <= 0.5
    sched.spend(500)
    pop2, _ = sched.next(settings, 30, 0.5, rng)  # small still behind (500 < 3000)
    assert sched.regime == "small"
    sched.spend(5000)
    assert sched.next(settings, 30, 0.5, rng) == (40, 0.5)  # small ahead: large again, doubled
    assert sched.used == {"large": 3000, "small": 5500}
