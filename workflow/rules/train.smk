# One training run per row x seed of the experiments table (thesis 1.2.2, 2.3.3).


rule train:
    output:
        log=f"{pipeline.RUN_DIR}/log.csv",
        tree=f"{pipeline.RUN_DIR}/tree.json",
        eval=f"{pipeline.RUN_DIR}/eval.csv",
        run=f"{pipeline.RUN_DIR}/run.json",
    log:
        "logs/train/{experiment}/seed{seed}.log",
    benchmark:
        "results/benchmarks/train/{experiment}/seed{seed}.tsv"
    conda:
        "../envs/tree-es.yaml"
    threads: config["train"]["threads"]
    resources:
        mem_mb=config["train"]["mem_mb"],
        runtime=lambda wildcards, threads: PLAN.train_runtime(wildcards.experiment, threads),
    params:
        config=lambda wildcards: PLAN.run_config(wildcards.experiment, int(wildcards.seed)),
        # outside the outputs, so a crashed or killed job resumes instead of starting over
        checkpoint="results/checkpoints/{experiment}/seed{seed}.ckpt",
        progress=config["train"]["progress"],
    script:
        "../scripts/train.py"
