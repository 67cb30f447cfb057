"""Snakemake script of rules tree_rules and animation: tree_es.study.readout for one env."""

import contextlib
import logging

from tree_es.pipeline import runs_folder
from tree_es.study import readout

with open(snakemake.log[0], "w") as log, contextlib.redirect_stdout(log), contextlib.redirect_stderr(log):
    logging.basicConfig(stream=log, level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    slug, runs = snakemake.wildcards.slug, runs_folder(snakemake.input.runs)
    if snakemake.rule == "animation":
        made = readout.animate_shown(
            snakemake.input.summary, slug, runs, snakemake.output[0], max_frames=snakemake.params.frames
        )
        print(f"animation of seed {made.seed}: {len(made.steps)} frames, {made.n_bytes} bytes")
    else:
        print(
            readout.write_rules(
                snakemake.input.summary, slug, runs, snakemake.output[0], n_episodes=snakemake.params.episodes
            )
        )
