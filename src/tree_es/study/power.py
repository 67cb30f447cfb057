"""Power of the primary family's tests (thesis ch. 3, "Setup": how many seeds a comparison needs).

Before a comparison is registered (tree_es.study.primary), the lead fixes its seeds from
tuning data: the chance that the test rejects at its Holm level when the models differ as
the pilot runs suggest. Two helpers:

- `permutation_power`: the exact permutation test of the difference of means, by simulation.
  Each simulated study draws n_a runs from the tree's pilot scores (plus `shift`) and n_b from
  the baseline's, with replacement, and tests them exactly; power is the share of studies
  with p <= level, with its Monte-Carlo standard error. `normal_samples` gives pilot samples
  from an effect size in standard deviations when there are no pilot runs yet.
- `count_power`: the exact test of counts (runs that solve or walk), exactly: the sum over
  every pair of binomial outcomes of its probability where the test rejects.

`holm_level` is the level the first (smallest) p of a family of k must pass.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.stats import binom

from .primary import count_p
from .significance import MAX_EXACT, MONTE_CARLO, min_p_value, permutation_test


@dataclass(frozen=True)
class Power:
    """The estimated power of a test and its Monte-Carlo standard error (0 when exact)."""

    power: float
    se: float
    studies: int  # simulated studies (0: computed exactly)


def holm_level(k: int, alpha: float = 0.05) -> float:
    """The level the smallest of k p-values must pass under Holm: alpha / k."""
    if k < 1:
        raise ValueError(f"k must be at least 1, got {k}")
    return alpha / k


def normal_samples(effect: float, size: int = 10_000, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Pilot samples (tree, baseline) of unit-variance normals whose means differ by `effect`."""
    rng = np.random.default_rng(seed)
    return rng.normal(effect, 1.0, size), rng.normal(0.0, 1.0, size)


def permutation_power(
    pilot_a: ArrayLike,
    pilot_b: ArrayLike,
    n_a: int,
    n_b: int,
    level: float = 0.05,
    alternative: str = "greater",
    shift: float = 0.0,
    studies: int = 2000,
    seed: int = 0,
    max_exact: int = MAX_EXACT,
    draws: int = MONTE_CARLO,
) -> Power:
    """Power of the exact permutation test (difference of means) with n_a vs n_b runs, by
    simulating `studies` studies from the pilot scores (runs drawn with replacement; `shift`
    added to a's). Zero without simulating when no outcome of n_a vs n_b runs reaches `level`.
    Each simulated study's test enumerates its splits up to `max_exact` of them and otherwise
    draws `draws` (`significance.permutation_test`); max_exact=0 trades the exact p of a
    study for speed (about 25x at 10 runs per arm, 5,000 draws), not the registered test's."""
    a, b = np.asarray(pilot_a, dtype=float).ravel(), np.asarray(pilot_b, dtype=float).ravel()
    if not (a.size and b.size):
        raise ValueError("pilot_a and pilot_b need at least one score each")
    if min_p_value(n_a, n_b, alternative, "mean") > level:
        return Power(0.0, 0.0, 0)
    rng = np.random.default_rng(seed)
    hits = 0
    for _ in range(studies):
        x = rng.choice(a, n_a) + shift
        y = rng.choice(b, n_b)
        hits += permutation_test(x, y, alternative, "mean", max_exact, draws).p <= level
    power = hits / studies
    return Power(power, math.sqrt(power * (1 - power) / studies), studies)


def count_power(
    p_a: float,
    p_b: float,
    n_a: int,
    n_b: int,
    level: float = 0.05,
    alternative: str = "greater",
    test: str = "fisher",
) -> Power:
    """Exact power of the count test when each a run succeeds with probability p_a and each b
    run with p_b: the probability of the outcomes (k_a, k_b) whose p is at most `level`."""
    for name, p in (("p_a", p_a), ("p_b", p_b)):
        if not 0.0 <= p <= 1.0:
            raise ValueError(f"{name} must be in [0, 1], got {p!r}")
    prob_a = binom.pmf(np.arange(n_a + 1), n_a, p_a)
    prob_b = binom.pmf(np.arange(n_b + 1), n_b, p_b)
    power = 0.0
    for ka in range(n_a + 1):
        for kb in range(n_b + 1):
            weight = prob_a[ka] * prob_b[kb]
            if weight > 0 and count_p(ka, n_a, kb, n_b, alternative, test) <= level:
                power += weight
    return Power(float(min(1.0, power)), 0.0, 0)
