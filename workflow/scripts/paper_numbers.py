"""Snakemake script of rule numbers: tree_es.study.paper.numbers.write_numbers on the summary and curves."""

import contextlib

from tree_es.study.paper.numbers import write_numbers

with open(snakemake.log[0], "w") as log, contextlib.redirect_stdout(log), contextlib.redirect_stderr(log):
    numbers = write_numbers(
        snakemake.input.summary,
        snakemake.output[0],
        reps=snakemake.params.reps,
        alpha=snakemake.params.alpha,
        seed=snakemake.params.seed,
        curves_csv=snakemake.input.curves,
        sanity_checks=snakemake.params.sanity_checks,
        primary_yaml=snakemake.input.primary,
        demo=(snakemake.params.demo_table, snakemake.params.demo),
    )
    print(f"{len(numbers)} macros written to {snakemake.output[0]}")
