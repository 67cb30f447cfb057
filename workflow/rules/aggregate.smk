# Gather the run folders into summary.csv, curves.csv and missing.csv: one environment's runs
# in results/envs/{slug}/ (what its figures, tables, rollouts and readouts read), every run in
# results/ (what the files across environments read). With partial=true only the run folders
# that exist are inputs, so nothing is trained.


localrules:
    aggregate,
    aggregate_env,


rule aggregate:
    input:
        PLAN.run_files(),
    output:
        summary=report(
            "results/summary.csv",
            caption="../report/summary.rst",
            category="Summary",
            labels={"table": "summary (one row per run)"},
        ),
        curves="results/curves.csv",
        missing="results/missing.csv",
    log:
        "logs/aggregate.log",
    conda:
        "../envs/tree-es.yaml"
    params:
        expected=PLAN.expected(),
        code=pipeline.code("aggregate"),
    script:
        "../scripts/aggregate.py"


rule aggregate_env:
    input:
        lambda wildcards: PLAN.run_files(wildcards.slug),
    output:
        **PLAN.aggregate_files("{slug}"),
    log:
        "logs/aggregate/{slug}.log",
    conda:
        "../envs/tree-es.yaml"
    params:
        expected=lambda wildcards: PLAN.expected(wildcards.slug),
        code=pipeline.code("aggregate"),
    script:
        "../scripts/aggregate.py"
