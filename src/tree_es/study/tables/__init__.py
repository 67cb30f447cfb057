"""Tables of the results chapter (thesis ch. 3), from results/summary.csv and missing.csv.

One module per kind of table: `results` (the numbers per environment and model, and their
LaTeX and Markdown), `hyperparameters` (the configuration in force), `comparisons` (interquartile
means, probabilities of improvement, the pre-registered primary family and the environments
pooled on fixed anchors), `growth` (how often trees grew; the growth comparison of one
environment); `layout` holds what they share. Every table of the comparison reads the role
model rows only (tree_es.study.aggregate.main_runs). `write_tables` writes them all at once;
the workflow writes one per rule (tree_es.study.table_registry).

LaTeX files are table bodies (caption, label, booktabs tabular, notes) to be ``\\input``
inside a ``table`` environment, as tree_es.paper does for ``tables/results_{slug}.tex``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from ...experiments import Experiment
from .. import anchors as random_anchors
from .. import primary
from ..aggregate import main_runs, read_missing
from .comparisons import aggregate_latex, improvement_latex, primary_latex, stats_latex
from .growth import growth_counts_latex, growth_latex, growth_slugs
from .hyperparameters import hyperparameter_frame, hyperparameter_latex
from .layout import missing_text
from .results import HEADER, NUMBER_COLUMNS, RESULTS_NOTE, results_latex, results_markdown, results_numbers

__all__ = [
    "HEADER",
    "NUMBER_COLUMNS",
    "RESULTS_NOTE",
    "TABLES",
    "aggregate_latex",
    "growth_counts_latex",
    "growth_latex",
    "growth_slugs",
    "hyperparameter_frame",
    "hyperparameter_latex",
    "improvement_latex",
    "missing_text",
    "primary_latex",
    "results_latex",
    "results_markdown",
    "results_numbers",
    "stats_latex",
    "write_tables",
]

TABLES = ("results", "stats", "poi", "primary", "aggregate", "growth_counts", "hyperparameters")
"""The tables over all environments: paper/tables/{name}.tex (with results/summary.md and one
results_{slug}.tex per environment, what the tables rule writes)."""


# ---- the pipeline's entry point -------------------------------------------------------------
def write_tables(
    summary_csv: str | Path,
    missing_csv: str | Path,
    experiments: Sequence[Experiment],
    table_source: str,
    outputs: dict[str, str | Path],
    per_env: dict[str, str | Path],
    reps: int = 2000,
    alpha: float = 0.05,
    seed: int = 0,
    growth_tables: dict[str, str | Path] | None = None,
    primary_yaml: str | Path | None = None,
    anchors_csv: str | Path | None = None,
    sanity_checks: Sequence[str] = (),
) -> None:
    """Write every table: `outputs` maps each of TABLES and markdown to its path, `per_env`
    each environment's slug to its results table, `growth_tables` each environment with
    growth variants to its growth comparison, `primary_yaml` the primary family
    (config/primary.yaml), `anchors_csv` the random policy's returns (results/random_policy.csv)
    and `sanity_checks` the envs the aggregate leaves out. The comparison's tables read role model rows."""
    everything = pd.read_csv(summary_csv)
    all_missing = read_missing(missing_csv)
    summary, missing = main_runs(everything), main_runs(all_missing)
    numbers = results_numbers(summary, missing)
    texts: dict[str | Path, str] = {
        "results": results_latex(numbers, missing),
        "stats": stats_latex(summary, missing, reps, alpha, seed),
        "poi": improvement_latex(summary, missing, reps, alpha, seed),
        "primary": primary_latex(summary, primary.load_family(primary_yaml), seed),
        "aggregate": aggregate_latex(
            summary, missing, random_anchors.read_anchors(anchors_csv), sanity_checks, reps, alpha, seed
        ),
        "growth_counts": growth_counts_latex(everything, all_missing),
        "hyperparameters": hyperparameter_latex(experiments, table_source),
        "markdown": results_markdown(numbers, missing),
    }
    texts.update({path: results_latex(numbers, missing, slug) for slug, path in per_env.items()})
    growth_tables = growth_tables or {}
    texts.update(
        {path: growth_latex(everything, all_missing, slug, reps, alpha, seed) for slug, path in growth_tables.items()}
    )
    paths: dict[str | Path, str | Path] = dict(outputs.items())
    paths.update((path, path) for path in [*per_env.values(), *growth_tables.values()])
    for key, text in texts.items():
        path = Path(paths[key])
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
