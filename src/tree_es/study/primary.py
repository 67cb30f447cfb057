"""The pre-registered primary family of the results chapter (thesis ch. 3, "Setup": the tests).

The chapter's verdicts come from a short list of comparisons fixed before the runs are
scored, one per thesis task: the tree experiment, the baseline experiment, the statistic,
the sidedness and why, the seeds per arm and the level. The list is data,
``config/primary.yaml``, read and checked once by `load_family`; Holm's correction runs over
every comparison the family lists and no other (`family_tests`): one listed but not yet
registered counts as p = 1 until it is, so a verdict given early can only get stronger when
the rest are tested, never weaker. Every other comparison the chapter shows is exploratory:
effect sizes and intervals, no verdict.

A comparison is written as::

    alpha: 0.05                         # family-wise level, Holm over the listed rows
    comparisons:
      - name: lander                    # unique, letters, digits, - and _
        registered: true                # false: listed, not yet fixed; not tested
        env: LunarLander-v3             # the env id both experiments run on
        tree: lander_tree_linear        # experiment names (a row of an experiments table)
        baseline: lander_mlp
        statistic: mean                 # one of STATISTICS
        alternative: greater            # greater, less or two-sided
        reason: the hypothesis predicts the tree ahead
        seeds: 10                       # runs per arm, fixed before they were scored

Statistics: ``mean``, the exact permutation test of the difference of mean test returns
(tree_es.study.significance); ``solved`` and ``walks``, counts of runs that solved the task
or walked, with Fisher's exact test on the 2 x 2 table of counts (``test: barnard`` for
Barnard's unconditional test instead).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml

from . import significance
from .aggregate import OUTCOMES
from .significance import ALTERNATIVES

STATISTICS = {
    "mean": "the difference of mean test returns per run (exact permutation test)",
    "solved": "the number of runs whose test mean reached the solve threshold (exact test on counts)",
    "walks": "the number of runs that walk: a test mean above 0 with at least half of the watched test episodes finishing or walking past a tenth of the course (exact test on counts)",
}
"""Statistic name -> what it measures, as the chapter states it."""

COUNT_TESTS = ("fisher", "barnard")
"""Exact tests of a 2 x 2 table of counts: Fisher's conditional test, Barnard's unconditional one."""

FIELDS = {
    "name": "unique name of the comparison",
    "registered": "true once the comparison is fixed; false: listed, not yet tested",
    "env": "the environment id both experiments ran on",
    "tree": "the tree experiment (a row of an experiments table)",
    "baseline": "the baseline experiment",
    "statistic": "one of: " + ", ".join(STATISTICS),
    "alternative": "one of: " + ", ".join(ALTERNATIVES),
    "reason": "why this sidedness, in one sentence",
    "seeds": "runs per arm, fixed before the runs were scored",
    "test": "for a count statistic: one of " + ", ".join(COUNT_TESTS) + " (default fisher)",
}
"""Keys of one comparison and what each holds; an unknown key is an error."""

REQUIRED = ("name", "env", "tree", "baseline", "statistic", "alternative", "reason", "seeds")
"""Keys a registered comparison must give (an unregistered one only its name)."""

TOP_KEYS = ("alpha", "comparisons")

COLUMNS = [
    "name",
    "env",
    "tree",
    "baseline",
    "statistic",
    "alternative",
    "seeds",
    "n_tree",
    "n_baseline",
    "estimate_tree",
    "estimate_baseline",
    "p",
    "min_p",
    "p_holm",
    "min_p_holm",
    "verdict",
]
"""Columns of `family_tests`: estimates are means (mean) or counts (solved, walks)."""


class FamilyError(ValueError):
    """config/primary.yaml breaks its schema; the message names the key and what it allows."""


@dataclass(frozen=True)
class Comparison:
    """One primary comparison: "tree scores higher than baseline" on one env, fixed in advance."""

    name: str
    registered: bool = False
    env: str | None = None
    tree: str | None = None
    baseline: str | None = None
    statistic: str | None = None
    alternative: str | None = None
    reason: str | None = None
    seeds: int | None = None
    test: str = "fisher"

    @property
    def counts(self) -> bool:
        """Whether the statistic is a count of runs (an exact test on a 2 x 2 table)."""
        return self.statistic in ("solved", "walks")


@dataclass(frozen=True)
class Family:
    """The primary family: its level and comparisons, registered or not."""

    alpha: float = 0.05
    comparisons: tuple[Comparison, ...] = field(default_factory=tuple)

    @property
    def registered(self) -> tuple[Comparison, ...]:
        """The comparisons that are tested; Holm runs over these."""
        return tuple(c for c in self.comparisons if c.registered)


def _fail(where: str, key: str, message: str) -> FamilyError:
    return FamilyError(f"{where}: {key}: {message}")


def _comparison(raw: Any, where: str) -> Comparison:
    if not isinstance(raw, Mapping):
        raise FamilyError(f"{where}: a comparison must be a mapping of {', '.join(FIELDS)}")
    unknown = [k for k in raw if k not in FIELDS]
    if unknown:
        raise _fail(where, str(unknown[0]), f"unknown key; allowed: {', '.join(FIELDS)}")
    if "name" not in raw or not re.fullmatch(r"[A-Za-z0-9_-]+", str(raw["name"])):
        raise _fail(where, "name", "required, letters, digits, - and _ only")
    where = f"{where} ({raw['name']})"
    registered = raw.get("registered", False)
    if not isinstance(registered, bool):
        raise _fail(where, "registered", f"must be true or false, got {registered!r}")
    values = {k: raw.get(k) for k in FIELDS if k not in ("name", "registered")}
    if registered:
        absent = [k for k in REQUIRED if raw.get(k) in (None, "")]
        if absent:
            raise _fail(where, absent[0], f"required once registered: {FIELDS[absent[0]]}")
    if values["statistic"] is not None and values["statistic"] not in STATISTICS:
        raise _fail(where, "statistic", f"{values['statistic']!r} is not one of {', '.join(STATISTICS)}")
    if values["alternative"] is not None and values["alternative"] not in ALTERNATIVES:
        raise _fail(where, "alternative", f"{values['alternative']!r} is not one of {', '.join(ALTERNATIVES)}")
    test = values["test"] if values["test"] is not None else "fisher"
    if test not in COUNT_TESTS:
        raise _fail(where, "test", f"{test!r} is not one of {', '.join(COUNT_TESTS)}")
    seeds = values["seeds"]
    if seeds is not None and (isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 2):
        raise _fail(where, "seeds", f"must be an integer of at least 2, got {seeds!r}")
    text = {k: (str(values[k]) if values[k] is not None else None) for k in ("env", "tree", "baseline", "reason")}
    return Comparison(
        name=str(raw["name"]),
        registered=registered,
        statistic=values["statistic"],
        alternative=values["alternative"],
        seeds=seeds,
        test=test,
        **text,
    )


def parse_family(raw: Any, where: str = "primary family") -> Family:
    """A Family from the parsed YAML; raises FamilyError naming the key and what it allows."""
    raw = {} if raw is None else raw
    if not isinstance(raw, Mapping):
        raise FamilyError(f"{where}: must be a mapping with keys {', '.join(TOP_KEYS)}")
    unknown = [k for k in raw if k not in TOP_KEYS]
    if unknown:
        raise _fail(where, str(unknown[0]), f"unknown key; allowed: {', '.join(TOP_KEYS)}")
    alpha = raw.get("alpha", 0.05)
    if isinstance(alpha, bool) or not isinstance(alpha, (int, float)) or not 0 < alpha < 1:
        raise _fail(where, "alpha", f"must be a number in (0, 1), got {alpha!r}")
    items = raw.get("comparisons") or []
    if not isinstance(items, list):
        raise _fail(where, "comparisons", "must be a list of comparisons")
    comparisons = tuple(_comparison(c, f"{where}: comparisons[{i}]") for i, c in enumerate(items))
    names = [c.name for c in comparisons]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise _fail(where, "name", f"{twice[0]!r} is used twice; names must be unique")
    return Family(float(alpha), comparisons)


def load_family(path: str | Path | None) -> Family:
    """Read and check config/primary.yaml; no path or no file: an empty family (nothing registered)."""
    if path is None or not Path(path).exists():
        return Family()
    return parse_family(yaml.safe_load(Path(path).read_text()), Path(path).as_posix())


# -- the statistics of one arm ---------------------------------------------------------------------


def _arm(summary: pd.DataFrame, env: str, experiment: str) -> pd.DataFrame:
    """The runs of one arm: its experiment's rows (names are unique across tables; `env` documents)."""
    return summary[summary["experiment"].astype(str) == experiment]


def successes(runs: pd.DataFrame, statistic: str) -> np.ndarray:
    """Per run, whether it counts for a count statistic: solved; or walks, as pre-registered
    (docs/decisions.md, "The count fallback"): a test mean above 0 with at least half of the
    watched test episodes finishing the course or walking past a tenth of it (summary columns
    test_finish and test_walk of `aggregate.OUTCOMES`)."""
    if statistic == "solved":
        return runs["solved"].map(lambda x: str(x).strip().lower() in ("true", "1", "1.0", "yes")).to_numpy(bool)
    columns = [f"test_{kind}" for kind in OUTCOMES]
    if not set(columns) <= set(runs.columns):
        raise KeyError(f"statistic walks needs the summary columns {', '.join(columns)} (watched test episodes)")
    counts = {c: pd.to_numeric(runs[c], errors="coerce") for c in columns}
    episodes = sum(counts.values())
    moving = counts["test_finish"] + counts["test_walk"]
    return ((pd.to_numeric(runs["test_mean"], errors="coerce") > 0) & (2 * moving >= episodes)).to_numpy(bool)


def count_p(k_a: int, n_a: int, k_b: int, n_b: int, alternative: str, test: str = "fisher") -> float:
    """Exact p of "a's share of successes is higher than b's" (greater), lower or either."""
    from scipy.stats import barnard_exact, fisher_exact

    if n_a < 1 or n_b < 1:
        return math.nan
    table = np.array([[k_a, n_a - k_a], [k_b, n_b - k_b]])
    if test == "barnard":
        if (table.sum(axis=0) == 0).any():  # a column of zeros: the two arms cannot differ
            return 1.0
        return float(barnard_exact(table, alternative=alternative).pvalue)
    return float(fisher_exact(table, alternative=alternative).pvalue)


def min_count_p(n_a: int, n_b: int, alternative: str, test: str = "fisher") -> float:
    """The smallest p the count test can give with n_a vs n_b runs: every a run succeeds, no b run."""
    if n_a < 1 or n_b < 1:
        return math.nan
    best = count_p(n_a, n_a, 0, n_b, alternative, test)
    if alternative == "less":
        best = count_p(0, n_a, n_b, n_b, alternative, test)
    return best


def min_p(c: Comparison, n_tree: int, n_baseline: int) -> float:
    """The smallest p comparison `c` can give with these runs per arm (the most extreme outcome)."""
    if c.counts:
        return min_count_p(n_tree, n_baseline, str(c.alternative), c.test)
    return significance.min_p_value(n_tree, n_baseline, str(c.alternative), "mean")


def _one(c: Comparison, summary: pd.DataFrame, seed: int) -> dict[str, Any]:
    a, b = _arm(summary, str(c.env), str(c.tree)), _arm(summary, str(c.env), str(c.baseline))
    row: dict[str, Any] = {k: getattr(c, k) for k in ("name", "env", "tree", "baseline", "statistic", "alternative")}
    row["seeds"] = c.seeds
    if c.counts:
        ka, kb = successes(a, str(c.statistic)), successes(b, str(c.statistic))
        row.update(n_tree=ka.size, n_baseline=kb.size, estimate_tree=int(ka.sum()), estimate_baseline=int(kb.sum()))
        row["p"] = count_p(int(ka.sum()), ka.size, int(kb.sum()), kb.size, str(c.alternative), c.test)
        row["_diff"] = ka.mean() - kb.mean() if ka.size and kb.size else math.nan
    else:
        xa = pd.to_numeric(a["test_mean"], errors="coerce").dropna().to_numpy()
        xb = pd.to_numeric(b["test_mean"], errors="coerce").dropna().to_numpy()
        row.update(n_tree=xa.size, n_baseline=xb.size)
        row["estimate_tree"] = float(xa.mean()) if xa.size else math.nan
        row["estimate_baseline"] = float(xb.mean()) if xb.size else math.nan
        row["p"] = significance.permutation_test(xa, xb, str(c.alternative), "mean", seed=seed).p
        row["_diff"] = row["estimate_tree"] - row["estimate_baseline"]
    row["min_p"] = min_p(c, row["n_tree"], row["n_baseline"])
    return row


def family_tests(summary: pd.DataFrame, family: Family, seed: int = 0) -> pd.DataFrame:
    """The registered comparisons tested on summary.csv's runs (columns env, experiment,
    test_mean, solved): raw p, its smallest possible value with the runs there are, both
    Holm-adjusted over the family's listed comparisons (one not yet registered as p = 1), and
    the `Verdict`. Empty when nothing is registered."""
    rows = [_one(c, summary, seed) for c in family.registered]
    out = pd.DataFrame(rows, columns=[*COLUMNS[:-3], "_diff"])
    out["p_holm"] = _holm_over_listed(out["p"].to_numpy(float), len(family.comparisons))
    out["min_p_holm"] = _holm_over_listed(out["min_p"].to_numpy(float), len(family.comparisons))
    out["verdict"] = [
        significance.verdict(d, ph, mph, str(alt), family.alpha)
        for d, ph, mph, alt in zip(out["_diff"], out["p_holm"], out["min_p_holm"], out["alternative"])
    ]
    return out[COLUMNS]


def _holm_over_listed(p: np.ndarray, listed: int) -> np.ndarray:
    """Holm over `listed` comparisons of which these `p` are tested: the others, and a tested
    one without runs (NaN, which stays NaN), count as p = 1."""
    untested = np.ones(listed - p.size)
    adjusted = significance.holm(np.r_[np.where(np.isnan(p), 1.0, p), untested])[: p.size]
    return np.where(np.isnan(p), np.nan, adjusted)


def seed_shortfalls(summary: pd.DataFrame, family: Family) -> list[str]:
    """One line per registered arm whose runs in the summary are fewer than its pre-registered seeds."""
    out = []
    for c in family.registered:
        for arm in (str(c.tree), str(c.baseline)):
            n = len(_arm(summary, str(c.env), arm))
            if c.seeds is not None and n < c.seeds:
                out.append(f"{c.name}: {arm} on {c.env} has {n} runs, {c.seeds} pre-registered")
    return out


def planned_shortfalls(seeds: Mapping[str, int], family: Family) -> list[str]:
    """One line per registered arm whose experiments-table row plans fewer seeds than registered
    (`seeds`: experiment name -> the row's seeds), or that no table holds."""
    out = []
    for c in family.registered:
        for arm in (str(c.tree), str(c.baseline)):
            if arm not in seeds:
                out.append(f"{c.name}: experiment {arm} is in no experiments table")
            elif c.seeds is not None and seeds[arm] < c.seeds:
                out.append(f"{c.name}: {arm} runs {seeds[arm]} seeds, {c.seeds} pre-registered")
    return out
