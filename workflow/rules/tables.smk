# Tables of the results chapter (paper/tables/*.tex, booktabs) and results/summary.md; the
# hyperparameters of the main and the shipped tables; a growth comparison per env with growth rows.
# They rerun when results/, the experiments table or the code they run change (TABLE_CODE:
# tree_es.study.tables and everything it imports); none of them trains.
from tree_es.study.tables import TABLES

# The pre-registered primary family (tree_es.study.primary): the chapter's only verdicts.
PRIMARY_FAMILY = "config/primary.yaml"


rule tables_results:
    input:
        summary="results/summary.csv",
        missing="results/missing.csv",
        experiments=config["experiments"],
        shipped=SHIPPED_TABLES,
        schema=EXPERIMENTS_SCHEMA,
        primary=PRIMARY_FAMILY,
        anchors=RANDOM_POLICY,
    output:
        **{name: f"paper/tables/{name}.tex" for name in TABLES},
        markdown="results/summary.md",
        per_env=expand("paper/tables/results_{slug}.tex", slug=SLUGS),
        growth=expand("paper/tables/growth_{slug}.tex", slug=GROWTH_SLUGS),
    log:
        "logs/tables.log",
    localrule: True
    conda:
        "../envs/tree-es.yaml"
    params:
        slugs=SLUGS,
        growth_slugs=GROWTH_SLUGS,
        stats=config["stats"],
        sanity_checks=config["sanity_checks"],
        code=TABLE_CODE,
    script:
        "../scripts/tables.py"


rule tables:
    input:
        table_files(),
    localrule: True
