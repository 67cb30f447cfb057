# Figures of the results chapter: one rule per kind of the figure registry
# (tree_es.study.figures.FIGURES): paper/figures/{kind}_{slug}.pdf|png per environment, or
# paper/figures/{kind}.pdf|png over all of them. Inputs, captions and report categories come
# from the registry entry; each rule reruns when its inputs in results/ change or when the
# code it runs changes (FIGURE_CODE: the figures package and everything it imports).
from tree_es.study.figures import FIGURES

# The random policy's returns per environment: the aggregate's fixed 0 (tree_es.study.anchors).
RANDOM_POLICY = "results/random_policy.csv"


rule random_policy:
    output:
        RANDOM_POLICY,
    log:
        "logs/random_policy.log",
    localrule: True
    conda:
        "../envs/tree-es.yaml"
    params:
        envs=[(slug, e.config.env, e.config.env_kwargs) for slug, e in {e.slug: e for e in REPORTED}.items()],
    script:
        "../scripts/random_policy.py"


for kind in FIGURES.values():

    rule:
        name:
            f"figure_{kind.name}"
        input:
            **({"curves": "results/curves.csv"} if kind.curves else {}),
            **({"anchors": RANDOM_POLICY} if kind.anchors else {}),
            summary="results/summary.csv",
            missing="results/missing.csv",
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
            caption=lambda wildcards, kind=kind: kind.report.format(
                env=ENV_NAME.get(wildcards.get("slug"), "every environment")
            ),
            options={**FIGURE_OPTIONS, "sanity_checks": config["sanity_checks"]},
            code=FIGURE_CODE,
        script:
            "../scripts/figure.py"


rule figures:
    input:
        figure_files(),
    localrule: True
