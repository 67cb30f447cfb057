"""The optimizer the search calls: CMA-ES (pycma) behind start / ask / tell / stop, and the
restart schedules that choose each new start's population and step size.

`CMA` is the only place that touches pycma. The search sees a mean, a step size, the
population it asks for, pycma's stop reasons and, for a warm growth restart, the search
distribution sigma^2 C as a matrix; it starts a new `CMA` with a given mean, step size and
(optionally) covariance. A `CMA` is a plain object, so a copy taken before `ask` is the
whole state to roll back to, and a pickle of it is a checkpoint.

Options a run's config sets (`Settings`): the population (pycma's default 4 + 3 ln n when 0),
a separable covariance (pycma's ``CMA_diagonal``: for every generation of a start, or for
its first N), and mirrored sampling (each draw z comes with -z, pycma's ``CMA_mirrors``
with ``CMA_mirrormethod`` 0). With every option at its default the pycma options are exactly
those of a plain `cma.CMAEvolutionStrategy`, so the search's results do not depend on this
module being here.

Restart schedules (`Restarts`), after Auger and Hansen (2005, IPOP) and Hansen (2009,
BIPOP): `none` keeps the first population; `ipop` doubles it at every restart; `bipop`
alternates a regime of doubling populations at the initial step size with a regime of
small populations, lambda_s = floor(lambda_0 (lambda_l / (2 lambda_0)) ** (u^2)), at step
size sigma0 * 10 ** (-2 u), u uniform in [0, 1), chosen whenever the small regime has used
fewer evaluations than the large one. Growth restarts of a tree keep the current regime's
population (the tree's shape changed, not the search's scale).
"""

from __future__ import annotations

import copy
import math
import os
import typing
from dataclasses import dataclass, field
from typing import Any, Literal

import cma
import numpy as np

RestartKind = Literal["none", "ipop", "bipop"]
RESTART_KINDS: tuple[str, ...] = typing.get_args(RestartKind)

#: `Settings.diagonal` for a separable covariance in every generation of a start
ALWAYS = -1


def default_popsize(n: int) -> int:
    """pycma's default population for n weights, int(4 + 3 ln n), in pycma's own arithmetic."""
    return int(4 + 3 * np.log(max(int(n), 1)))


class _Randn:
    """pycma's `randn` option backed by the run's own seeded Generator (no global random state)."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng

    def __call__(self, *shape: int) -> np.ndarray:
        return self.rng.standard_normal(shape)


@dataclass(frozen=True)
class Settings:
    """What a run's config says about CMA-ES itself (TrainConfig.optimizer_settings)."""

    popsize: int = 0  # 0: pycma's default for the number of weights
    diagonal: int = 0  # 0: full covariance; ALWAYS: separable throughout; N: separable for N generations
    mirrored: bool = False

    def population(self, n: int) -> int:
        """The population of a first start with n weights."""
        return self.popsize if self.popsize else default_popsize(n)


class CMA:
    """One start of CMA-ES on a weight vector, from a mean, a step size and optionally a
    covariance matrix (sigma^2 C is the search distribution; `covariance` is C)."""

    def __init__(
        self,
        x0: np.ndarray,
        sigma: float,
        popsize: int,
        rng: np.random.Generator,
        settings: Settings = Settings(),
        covariance: np.ndarray | None = None,
    ) -> None:
        x0 = np.asarray(x0, dtype=float)
        opts: dict[str, Any] = {
            "randn": _Randn(rng),
            "seed": math.nan,
            "verbose": -9,
            "verb_log": 0,
            "verb_disp": 0,
            "verb_filenameprefix": os.devnull,
            "popsize": int(popsize),
        }
        if settings.diagonal:
            opts["CMA_diagonal"] = True if settings.diagonal == ALWAYS else int(settings.diagonal)
        if settings.mirrored:
            opts["CMA_mirrors"] = int(popsize) // 2
            opts["CMA_mirrormethod"] = 0
        if covariance is not None and settings.diagonal:
            # a separable start takes the old variances as its coordinate-wise scaling
            opts["CMA_stds"] = np.sqrt(np.diag(covariance))
        self._es = cma.CMAEvolutionStrategy(x0, float(sigma), opts)
        if covariance is not None and not settings.diagonal:
            self._es.sm.C = np.array(covariance, dtype=float)
            self._es.sm._decompose_C()  # refresh pycma's eigendecomposition (B, D) of C
        self.settings = settings

    # ---- the loop's calls --------------------------------------------------------------
    def ask(self) -> np.ndarray:
        """A population, one individual per row."""
        return np.asarray(self._es.ask())

    def tell(self, X: np.ndarray, losses: np.ndarray) -> None:
        """The population's losses (lower is better), in the order `ask` gave it."""
        self._es.tell(list(X), list(losses))

    def stop(self) -> dict[str, Any]:
        """pycma's termination reasons (e.g. {"tolfun": 1e-11}); empty while it goes on."""
        return dict(self._es.stop())

    def copy(self) -> CMA:
        """An independent copy (its sampler's random state included): the state to roll back to."""
        return copy.deepcopy(self)

    # ---- what the search reads ---------------------------------------------------------
    @property
    def mean(self) -> np.ndarray:
        return np.array(self._es.mean, dtype=float)

    @property
    def sigma(self) -> float:
        return float(self._es.sigma)

    @property
    def popsize(self) -> int:
        return int(self._es.popsize)

    def distribution(self) -> np.ndarray | None:
        """sigma^2 C, the search distribution's covariance as an n x n matrix; None where pycma
        keeps no matrix (a separable start gives its diagonal)."""
        C = getattr(self._es.sm, "C", None)
        if isinstance(C, np.ndarray) and C.ndim == 2:
            return self._es.sigma**2 * C
        stds = np.asarray(self._es.stds, dtype=float)  # sigma * per-coordinate scaling
        return np.diag(stds**2) if stds.ndim == 1 and stds.size else None


def grown_covariance(cov: np.ndarray | None, source: np.ndarray, group: np.ndarray) -> np.ndarray | None:
    """The old search distribution (sigma^2 C) carried over to the grown coordinates.

    Kept coordinates keep their covariance block; each copied node gets a copy of its
    source's block, uncorrelated with the rest (a block-diagonal of principal submatrices
    of a positive definite matrix is positive definite). Fresh weights get the mean variance.
    """
    if cov is None:
        return None
    n = len(source)
    out = np.zeros((n, n))
    fresh_var = float(np.mean(np.diag(cov)))
    for g in np.unique(group):
        idx = np.flatnonzero(group == g)
        src = source[idx]
        known = src >= 0
        ii, ss = idx[known], src[known]
        out[np.ix_(ii, ii)] = cov[np.ix_(ss, ss)]
        out[idx[~known], idx[~known]] = fresh_var
    return out


@dataclass
class Restarts:
    """The population and step size of each start of one run: `next` for a restart that is
    not a growth, `population` for any start (a growth keeps the regime); `spend` counts the
    evaluations each regime has used (BIPOP's choice)."""

    kind: str = "none"
    large: int = 0  # restarts in the large (IPOP) regime so far: the population's doubling
    small: int = 0  # the small regime's population (0: in the large regime)
    used: dict[str, int] = field(default_factory=lambda: {"large": 0, "small": 0})

    @property
    def regime(self) -> str:
        return "small" if self.small else "large"

    def population(self, settings: Settings, n: int) -> int:
        """The population of a start with n weights in the current regime."""
        return self.small or settings.population(n) * 2**self.large

    def spend(self, evaluations: int) -> None:
        """Count evaluations against the current regime."""
        self.used[self.regime] += int(evaluations)

    def next(self, settings: Settings, n: int, sigma0: float, rng: np.random.Generator) -> tuple[int, float]:
        """Move to the next restart's regime; its population and step size (rng: BIPOP's draw)."""
        if self.kind == "none":
            return self.population(settings, n), sigma0
        base = settings.population(n)
        if self.kind == "bipop" and self.large > 0 and self.used["small"] < self.used["large"]:
            u = float(rng.uniform())
            self.small = max(int(base * (0.5 * 2**self.large) ** (u * u)), 2)
            return self.small, sigma0 * 10 ** (-2 * u)
        self.large += 1
        self.small = 0
        return self.population(settings, n), sigma0
