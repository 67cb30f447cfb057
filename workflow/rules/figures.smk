# Figures of the results chapter: one rule per kind of the figure registry
# (tree_es.study.figures.FIGURES): paper/figures/{kind}_{slug}.pdf|png per environment, or
# paper/figures/{kind}.pdf|png over all of them. Captions and report categories come from the
# registry entry, inputs from tree_es.pipeline (a per-env figure reads its env's aggregates in
# results/envs/{slug}/, so it reruns only when that env's runs change); each rule reruns when
# the code it runs changes too (the figures package and everything it imports).
from tree_es.study.figures import FIGURES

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
