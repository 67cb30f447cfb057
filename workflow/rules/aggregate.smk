# Gather the run folders into results/summary.csv, curves.csv and missing.csv.
# With partial=true only the run folders that exist are inputs, so nothing is trained.


localrules:
    aggregate,


rule aggregate:
    input:
        run_files,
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
        expected=[{**run, "path": run_dir(run["experiment"], run["seed"])} for run in expected_runs()],
        code=AGGREGATE_CODE,
    script:
        "../scripts/aggregate.py"
