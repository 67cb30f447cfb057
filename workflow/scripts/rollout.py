"""Snakemake script of rule rollout: tree_es.study.rollout.rollout_best for one env."""

import contextlib
import logging

from tree_es.pipeline import runs_folder
from tree_es.study.rollout import rollout_best

with open(snakemake.log[0], "w") as log, contextlib.redirect_stdout(log), contextlib.redirect_stderr(log):
    logging.basicConfig(stream=log, level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    run = rollout_best(
        snakemake.input.summary,
        snakemake.wildcards.slug,
        runs_folder(snakemake.input.runs),
        snakemake.output.pdf,
        snakemake.output.png,
        snakemake.output.gif,
        n_frames=snakemake.params.frames,
        gif_frames=snakemake.params.gif_frames,
        fps=snakemake.params.gif_fps,
    )
    print(f"rollout of {run}")
