# The thesis chapter (chapter 3, "Experiments"): numbers and generated passages from the
# summary, rollout pictures of each env's best run, and paper/thesis.pdf by latexmk.
#
#   snakemake --cores 2 paper          # everything up to paper/thesis.pdf
#   snakemake --cores 2 rollouts       # only the rollout filmstrips and GIFs
#   snakemake --cores 2 readouts       # the best trees' rules tables and tree-and-rollout GIFs, and
#                                      # the switch table of all envs (paper/tables/switches.tex)
#
# LaTeX is a system dependency (docs/paper.md):
#   apt-get install -y --no-install-recommends latexmk texlive-latex-recommended
include: "paper_setup.smk"


localrules:
    numbers,
    sections,
    rollout,
    rollouts,
    tree_rules,
    switches,
    animation,
    readouts,
    paper,


rule numbers:
    input:
        summary="results/summary.csv",
        curves="results/curves.csv",
        primary=pipeline.PRIMARY_FAMILY,
    output:
        "paper/generated/numbers.tex",
    log:
        "logs/paper/numbers.log",
    conda:
        "../envs/tree-es.yaml"
    params:
        reps=config["stats"]["reps"],
        alpha=config["stats"]["alpha"],
        seed=config["stats"]["seed"],
        sanity_checks=config["sanity_checks"],
        demo_table=config["experiments"],
        demo=[e.name for e in PLAN.experiments],
        code=pipeline.code("numbers"),
    script:
        "../scripts/paper_numbers.py"


rule sections:
    input:
        summary="results/summary.csv",
        missing="results/missing.csv",
        figures=PLAN.chapter_figures(),
        tables=PLAN.chapter_tables(),
    output:
        sections="paper/generated/results_sections.tex",
        setup="paper/generated/setup_envs.tex",
    log:
        "logs/paper/sections.log",
    conda:
        "../envs/tree-es.yaml"
    params:
        base=lambda wildcards, output: os.path.dirname(os.path.dirname(output.sections)),  # paper/
        code=pipeline.code("sections"),
    script:
        "../scripts/paper_sections.py"


rule rollout:
    input:
        summary=PLAN.aggregate_files("{slug}")["summary"],
        runs=lambda wildcards: PLAN.run_files(wildcards.slug),
    output:
        pdf=report(
            "paper/figures/rollout_{slug}.pdf",
            caption="../report/rollout_filmstrip.rst",
            category=env_category,
            labels={"figure": "rollout", "format": "PDF"},
        ),
        png=report(
            "paper/figures/rollout_{slug}.png",
            caption="../report/rollout_filmstrip.rst",
            category=env_category,
            labels={"figure": "rollout", "format": "PNG"},
        ),
        gif=report(
            "paper/figures/rollout_{slug}.gif",
            caption="../report/rollout_gif.rst",
            category=env_category,
            labels={"figure": "rollout", "format": "GIF"},
        ),
    log:
        "logs/rollout/{slug}.log",
    conda:
        "../envs/tree-es.yaml"
    params:
        frames=PAPER["rollout_frames"],
        gif_frames=PAPER["gif_frames"],
        gif_fps=PAPER["gif_fps"],
        code=pipeline.code("rollout"),
    script:
        "../scripts/rollout.py"


rule rollouts:
    input:
        PLAN.rollout_files(),


rule tree_rules:
    input:
        summary=PLAN.aggregate_files("{slug}")["summary"],
        runs=lambda wildcards: PLAN.run_files(wildcards.slug),
    output:
        "paper/tables/rules_{slug}.tex",
    log:
        "logs/readout/rules_{slug}.log",
    conda:
        "../envs/tree-es.yaml"
    params:
        episodes=PAPER["readout_episodes"],
        code=pipeline.code("readout"),
    script:
        "../scripts/readout.py"


# Replays the first test episodes of every main run (SWITCH_EPISODES, fewer on the walkers:
# tree_es.study.switches.switch_episodes); about 40 s on one core for the default config.
rule switches:
    input:
        summary="results/summary.csv",
        runs=PLAN.run_files(),
    output:
        pipeline.SWITCHES_TABLE,
    log:
        "logs/readout/switches.log",
    conda:
        "../envs/tree-es.yaml"
    params:
        episodes=SWITCH_EPISODES,
        long_episodes=SWITCH_EPISODES_LONG,
        code=pipeline.code("switches"),
    script:
        "../scripts/switches.py"


rule animation:
    input:
        summary=PLAN.aggregate_files("{slug}")["summary"],
        runs=lambda wildcards: PLAN.run_files(wildcards.slug),
    output:
        report(
            "paper/figures/animation_{slug}.gif",
            caption="../report/animation.rst",
            category=env_category,
            labels={"figure": "tree and rollout", "format": "GIF"},
        ),
    log:
        "logs/readout/animation_{slug}.log",
    conda:
        "../envs/tree-es.yaml"
    params:
        frames=PAPER["animation_frames"],
        code=pipeline.code("readout"),
    script:
        "../scripts/readout.py"


rule readouts:
    input:
        PLAN.readout_files(),


rule paper:
    input:
        tex="paper/thesis.tex",
        bib="paper/references.bib",
        numbers="paper/generated/numbers.tex",
        sections="paper/generated/results_sections.tex",
        setup="paper/generated/setup_envs.tex",
        figures=PLAN.chapter_figures(),
        tables=PLAN.chapter_tables(),
        rollouts=PLAN.rollout_files(),
        latex=latex_or_stop,
    output:
        report("paper/thesis.pdf", caption="../report/paper_thesis.rst", category="Thesis"),
    log:
        "logs/paper/latexmk.log",
    conda:
        "../envs/tree-es.yaml"
    params:
        packages=LATEX_PACKAGES,
        install=LATEX_INSTALL,
    script:
        "../scripts/paper_build.py"
