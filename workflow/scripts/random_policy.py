"""Snakemake script of rule random_policy: tree_es.study.anchors.write_random_policy per environment."""

import contextlib

from tree_es.study.anchors import write_random_policy

with open(snakemake.log[0], "w") as log, contextlib.redirect_stdout(log), contextlib.redirect_stderr(log):
    table = write_random_policy(snakemake.params.envs, snakemake.output[0])
    print(table.to_string(index=False))
