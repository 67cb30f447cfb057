# One training run per row x seed of the experiments table (thesis 1.2.2, 2.3.3).


rule train:
    output:
        log=f"{RUN_DIR}/log.csv",
        tree=f"{RUN_DIR}/tree.json",
        eval=f"{RUN_DIR}/eval.csv",
        run=f"{RUN_DIR}/run.json",
    log:
        "logs/train/{experiment}/seed{seed}.log",
    benchmark:
        "results/benchmarks/train/{experiment}/seed{seed}.tsv"
    conda:
        "../envs/tree-es.yaml"
    threads: config["train"]["threads"]
    resources:
        mem_mb=config["train"]["mem_mb"],
        runtime=train_runtime,
    params:
        config=run_config,
        # outside the outputs, so a crashed or killed job resumes instead of starting over
        checkpoint="results/checkpoints/{experiment}/seed{seed}.ckpt",
        progress=config["train"]["progress"],
    script:
        "../scripts/train.py"
