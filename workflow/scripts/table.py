"""Snakemake script of the table rules: tree_es.study.table_registry.write_table for one kind (and env)."""

import contextlib

from tree_es.experiments import load_experiments
from tree_es.study.table_registry import TableData, TableOptions, write_table

with open(snakemake.log[0], "w") as log, contextlib.redirect_stdout(log), contextlib.redirect_stderr(log):
    sources = list(snakemake.input.get("experiments", []))
    data = TableData(
        snakemake.input.get("summary"),
        snakemake.input.get("missing"),
        [e for path in sources for e in load_experiments(path, check_envs=False)],
        ", ".join(sources),
        primary_yaml=snakemake.input.get("primary"),
        anchors_csv=snakemake.input.get("anchors"),
    )
    kind, slug = snakemake.rule.removeprefix("table_"), snakemake.wildcards.get("slug")
    write_table(kind, snakemake.output[0], data, slug, TableOptions(**snakemake.params.options))
    print(f"table {kind}{f' of {slug}' if slug else ''}: {snakemake.output[0]}")
