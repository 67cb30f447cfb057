# tree-es: train interpretable binary-tree policies with CMA-ES on Gymnasium tasks and
# regenerate the thesis's results chapter. `snakemake --cores 2` runs config/config.yaml;
# choose another experiments table with --config experiments=config/other.tsv or another
# config with --configfile config/thesis.yaml. See config/README.md and docs/pipeline.md.
import os

from snakemake.utils import min_version

# BLAS threads: Snakemake itself sets OMP_NUM_THREADS, OPENBLAS_NUM_THREADS and MKL_NUM_THREADS
# of every script job to the job's `threads` (train: config train.threads); training pins BLAS
# to one thread whatever they say (tree_es.blas), since splitting pycma's matrix products over
# threads changes a run's files (docs/decisions.md, "One BLAS thread"); nothing to set here.
min_version("8.0")


configfile: "config/config.yaml"


report: "workflow/report/workflow.rst"


PAPER_TARGETS = []  # workflow/rules/paper.smk adds the thesis's files


include: "workflow/rules/common.smk"
include: "workflow/rules/train.smk"
include: "workflow/rules/aggregate.smk"
include: "workflow/rules/figures.smk"
include: "workflow/rules/tables.smk"
include: "workflow/rules/paper.smk"


localrules:
    all,


rule all:
    default_target: True
    input:
        [] if config["partial"] else run_targets(),
        AGGREGATES,
        figure_files(),
        table_files(),
        PAPER_TARGETS,


# Under --keep-going, draw the figures and tables from the runs that exist. This starts a
# second Snakemake (common.smk, draw_partial_results) on purpose: Snakemake has no way to run
# the jobs downstream of a failed one, and the second run's DAG (config partial=true: only
# local aggregate/figure/table rules over existing run folders, nothing trains) is the only
# way to reuse those rules unchanged. It runs once, after every job of this run has ended.
onerror:
    draw_partial_results()
