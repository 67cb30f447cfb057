"""Snakemake script of rule tables_results: tree_es.study.tables.write_tables (main and shipped tables)."""

import contextlib

from tree_es.experiments import load_experiments
from tree_es.study.tables import TABLES, write_tables

with open(snakemake.log[0], "w") as log, contextlib.redirect_stdout(log), contextlib.redirect_stderr(log):
    out = snakemake.output
    sources = [snakemake.input.experiments, *snakemake.input.shipped]
    write_tables(
        snakemake.input.summary,
        snakemake.input.missing,
        [e for path in sources for e in load_experiments(path, check_envs=False)],
        ", ".join(sources),
        {key: out[key] for key in (*TABLES, "markdown")},
        dict(zip(snakemake.params.slugs, out.per_env)),
        growth_tables=dict(zip(snakemake.params.growth_slugs, out.growth)),
        primary_yaml=snakemake.input.primary,
        anchors_csv=snakemake.input.anchors,
        sanity_checks=snakemake.params.sanity_checks,
        **snakemake.params.stats,
    )
