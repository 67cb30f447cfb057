# tree-es: train interpretable binary-tree policies with CMA-ES on Gymnasium tasks and
# regenerate the thesis's results chapter. `snakemake --cores 2` runs config/config.yaml;
# choose another experiments table with --config experiments=config/other.tsv or another
# config with --configfile config/thesis.yaml. See config/README.md and docs/pipeline.md.
from snakemake.utils import min_version

# BLAS threads: Snakemake itself sets OMP_NUM_THREADS, OPENBLAS_NUM_THREADS and MKL_NUM_THREADS
# of every script job to the job's `threads` (train: config train.threads); training pins BLAS
# to one thread whatever they say (tree_es.blas), since splitting pycma's matrix products over
# threads changes a run's files (docs/decisions.md, "One BLAS thread"); nothing to set here.
min_version("8.0")


configfile: "config/config.yaml"


report: "workflow/report/workflow.rst"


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
        PLAN.default_targets(pdf=LATEX_READY),
