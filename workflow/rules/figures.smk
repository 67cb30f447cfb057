# Figures of the results chapter: one rule per kind of the figure registry
# (tree_es.study.figures.FIGURES): paper/figures/{kind}_{slug}.pdf|png per environment, or
# paper/figures/{kind}.pdf|png over all of them. Captions and report categories come from the
# registry entry, inputs from tree_es.pipeline (a per-env figure reads its env's aggregates in
# results/envs/{slug}/, so it reruns only when that env's runs change; the figure across
# environments reads every run's and the random policy's returns); each rule reruns when the
# code it runs changes too (the figures package and everything it imports).
from tree_es.study.figures import FIGURES


# The random policy's returns per environment: the aggregate's fixed 0 (tree_es.study.anchors).
rule random_policy:
    output:
        pipeline.RANDOM_POLICY,
    log:
        "logs/random_policy.log",
    localrule: True
    conda:
        "../envs/tree-es.yaml"
    params:
        envs=PLAN.random_policy_envs,
    script:
        "../scripts/random_policy.py"


for kind in FIGURES.values():

    rule:
        name:
            f"figure_{kind.name}"
        input:
            **PLAN.figure_inputs(kind),
        output:
            **{
                ext: report(
                    f"paper/figures/{kind.stem('{slug}')}.{ext}",
                    caption="../report/figure.rst",
                    category=env_category if kind.per_env else "Summary",
                    labels={"figure": kind.name, "format": ext.upper()},
                )
                for ext in ("pdf", "png")
            },
        log:
            f"logs/figures/{kind.stem('{slug}')}.log",
        localrule: True
        conda:
            "../envs/tree-es.yaml"
        params:
            kind=kind.name,
            # the report caption of the job: the registry's, with its env's readable name
            caption=lambda wildcards, kind=kind: PLAN.figure_caption(kind, wildcards.get("slug")),
            options=PLAN.figure_options,
            code=pipeline.code("figures"),
        script:
            "../scripts/figure.py"


rule figures:
    input:
        PLAN.figure_files(),
    localrule: True
