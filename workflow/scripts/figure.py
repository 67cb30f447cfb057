"""Snakemake script of the figure rules: tree_es.study.figures.make_figure for one kind (and env)."""

import contextlib

from tree_es.study.figures import make_figure

with open(snakemake.log[0], "w") as log, contextlib.redirect_stdout(log), contextlib.redirect_stderr(log):
    make_figure(
        snakemake.params.kind,
        snakemake.input.summary,
        snakemake.input.get("curves"),
        snakemake.input.missing,
        [snakemake.output.pdf, snakemake.output.png],
        slug=snakemake.wildcards.get("slug"),
        options=snakemake.params.options,
        anchors_csv=snakemake.input.get("anchors"),
    )
