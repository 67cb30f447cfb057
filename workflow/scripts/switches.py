"""Snakemake script of rule switches: tree_es.study.switches.write_switches (paper/tables/switches.tex)."""

import contextlib
import logging
import time

from tree_es.pipeline import runs_folder
from tree_es.study.switches import write_switches

with open(snakemake.log[0], "w") as log, contextlib.redirect_stdout(log), contextlib.redirect_stderr(log):
    logging.basicConfig(stream=log, level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    start = time.perf_counter()
    switches = write_switches(
        snakemake.input.summary,
        runs_folder(snakemake.input.runs),
        snakemake.output[0],
        n_episodes=snakemake.params.episodes,
        long_episodes=snakemake.params.long_episodes,
    )
    steps = int((switches["episodes"] * switches["length"]).sum())
    print(f"replayed {len(switches)} runs, {steps} steps, in {time.perf_counter() - start:.1f} s")
