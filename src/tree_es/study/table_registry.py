"""The table registry of the results chapter (thesis ch. 3): one entry per table kind.

Each `TableKind` names the file it writes (per environment: `{slug}` in its path), which
environments get it, what it reads besides the aggregates (the experiments tables, the primary
family config/primary.yaml, the random policy's returns results/random_policy.csv), and its
text function (one signature: `TableData`, env slug or None, `TableOptions` -> str), which
calls the formatting functions of `tree_es.study.tables`. One Snakemake rule per kind
(workflow/rules/tables.smk) and the target lists (`tree_es.pipeline`) derive from `TABLES`;
`write_table` is what a rule's script calls. Adding a table kind is one entry here plus its
function in tables.

The comparison's tables read role model rows only; growth tables every row
(`tree_es.study.aggregate.main_runs`), as `tree_es.study.tables.write_tables` does.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Literal

import pandas as pd

from ..experiments import Experiment
from . import primary, tables
from .aggregate import main_runs, read_missing
from .anchors import read_anchors


@dataclass(frozen=True)
class TableOptions:
    """The bootstrap settings of config["stats"] and the environments config["sanity_checks"] names."""

    reps: int = 2000  # bootstrap resamples of the confidence intervals
    alpha: float = 0.05  # 1 - the intervals' level
    seed: int = 0  # seed of the resampling
    sanity_checks: tuple[str, ...] = ()  # envs (display names) the aggregate across envs leaves out

    def __post_init__(self) -> None:
        object.__setattr__(self, "sanity_checks", tuple(self.sanity_checks))


@dataclass
class TableData:
    """What a table reads: summary.csv and missing.csv (all of them or one env's), the rows of
    the experiments tables and the name of their files, the primary family and the random
    policy's returns (none: an empty family, no anchors)."""

    summary_csv: str | Path | None = None
    missing_csv: str | Path | None = None
    experiments: Sequence[Experiment] = ()
    source: str = ""
    primary_yaml: str | Path | None = None
    anchors_csv: str | Path | None = None

    @cached_property
    def everything(self) -> pd.DataFrame:
        """summary.csv, every role."""
        if self.summary_csv is None:
            raise ValueError("this table needs summary.csv, which was not given")
        return pd.read_csv(self.summary_csv)

    @cached_property
    def all_missing(self) -> pd.DataFrame:
        """missing.csv, every role."""
        if self.missing_csv is None:
            raise ValueError("this table needs missing.csv, which was not given")
        return read_missing(self.missing_csv)

    @cached_property
    def summary(self) -> pd.DataFrame:
        """The comparison's runs (role model)."""
        return main_runs(self.everything)

    @cached_property
    def missing(self) -> pd.DataFrame:
        """The comparison's missing runs (role model)."""
        return main_runs(self.all_missing)

    @cached_property
    def numbers(self) -> pd.DataFrame:
        """tree_es.study.tables.results_numbers of the comparison."""
        return tables.results_numbers(self.summary, self.missing)

    @cached_property
    def family(self) -> primary.Family:
        """The pre-registered primary family (tree_es.study.primary.load_family)."""
        return primary.load_family(self.primary_yaml)

    @cached_property
    def anchors(self) -> dict[str, float]:
        """Slug -> the random policy's mean return (tree_es.study.anchors.read_anchors)."""
        return read_anchors(self.anchors_csv)


Text = Callable[[TableData, "str | None", TableOptions], str]
Needs = Literal["runs", "growth"]


@dataclass(frozen=True)
class TableKind:
    """One kind of table: `path` per env (with `{slug}`), or once over all environments."""

    name: str
    path: str
    text: Text
    per_env: bool = False
    needs: Needs = "runs"  # runs: every env; growth: the envs with growth rows
    experiments: bool = False  # reads the experiments tables (main and shipped), not results/
    primary: bool = False  # reads the primary family (config/primary.yaml)
    anchors: bool = False  # reads the random policy's returns (results/random_policy.csv)

    @property
    def stem(self) -> str:
        """The file name without extension (with `{slug}` for a per-env kind): its log's name."""
        return Path(self.path).stem

    def file(self, slug: str | None = None) -> str:
        """The file this kind writes (for one env `slug` if per_env)."""
        return self.path.format(slug=slug) if self.per_env else self.path


TABLES: dict[str, TableKind] = {
    k.name: k
    for k in (
        TableKind(
            "results_env",
            "paper/tables/results_{slug}.tex",
            lambda d, slug, o: tables.results_latex(d.numbers, d.missing, slug),
            per_env=True,
        ),
        TableKind(
            "growth_env",
            "paper/tables/growth_{slug}.tex",
            lambda d, slug, o: tables.growth_latex(d.everything, d.all_missing, str(slug), o.reps, o.alpha, o.seed),
            per_env=True,
            needs="growth",
        ),
        TableKind("results", "paper/tables/results.tex", lambda d, slug, o: tables.results_latex(d.numbers, d.missing)),
        TableKind(
            "stats",
            "paper/tables/stats.tex",
            lambda d, slug, o: tables.stats_latex(d.summary, d.missing, o.reps, o.alpha, o.seed),
        ),
        TableKind(
            "poi",
            "paper/tables/poi.tex",
            lambda d, slug, o: tables.improvement_latex(d.summary, d.missing, o.reps, o.alpha, o.seed),
        ),
        TableKind(
            "primary",
            "paper/tables/primary.tex",
            lambda d, slug, o: tables.primary_latex(d.summary, d.family, o.seed),
            primary=True,
        ),
        TableKind(
            "aggregate",
            "paper/tables/aggregate.tex",
            lambda d, slug, o: tables.aggregate_latex(
                d.summary, d.missing, d.anchors, o.sanity_checks, o.reps, o.alpha, o.seed
            ),
            anchors=True,
        ),
        TableKind(
            "growth_counts",
            "paper/tables/growth_counts.tex",
            lambda d, slug, o: tables.growth_counts_latex(d.everything, d.all_missing),
        ),
        TableKind(
            "hyperparameters",
            "paper/tables/hyperparameters.tex",
            lambda d, slug, o: tables.hyperparameter_latex(d.experiments, d.source),
            experiments=True,
        ),
        TableKind(
            "markdown",
            "results/summary.md",
            lambda d, slug, o: tables.results_markdown(d.numbers, d.missing),
        ),
    )
}
"""Table kind -> its entry: the per-environment kinds first, then those over all environments."""


def write_table(
    kind: str,
    out: str | Path,
    data: TableData,
    slug: str | None = None,
    options: TableOptions | None = None,
) -> str:
    """Write one table kind (for one env `slug`, or over all) to `out`; returns its text."""
    if kind not in TABLES:
        raise ValueError(f"unknown table kind {kind!r}; known: {', '.join(TABLES)}")
    text = TABLES[kind].text(data, slug, options or TableOptions())
    path = Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return text
