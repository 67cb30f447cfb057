# Tables of the results chapter (paper/tables/*.tex, booktabs) and results/summary.md: one rule
# per kind of the table registry (tree_es.study.table_registry.TABLES), per environment
# (results_{slug}.tex; growth_{slug}.tex for envs with growth rows, reading that env's
# aggregates) or over all of them (the pre-registered primary family, config/primary.yaml, and
# the aggregate on the random policy's anchors among them); the hyperparameters of the main and
# the shipped tables. They rerun when what they read or the code they run changes; none of them
# trains.
from tree_es.study.table_registry import TABLES

for kind in TABLES.values():

    rule:
        name:
            f"table_{kind.name}"
        input:
            **PLAN.table_inputs(kind, schema=EXPERIMENTS_SCHEMA),
        output:
            kind.path,
        log:
            f"logs/tables/{kind.stem}.log",
        localrule: True
        conda:
            "../envs/tree-es.yaml"
        # the script reads the kind off the rule's name (a param "results" would look like a path
        # prefix of results/summary.csv to snakemake --lint)
        params:
            options=PLAN.table_options,
            code=pipeline.code("tables"),
        script:
            "../scripts/table.py"


rule tables:
    input:
        PLAN.table_files(),
    localrule: True
