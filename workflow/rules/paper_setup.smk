# Settings and checks of the thesis stage (no rules; workflow/rules/paper.smk includes it):
# config["paper"] (its keys, bounds and defaults are in workflow/schemas/config.schema.yaml)
# and LaTeX detection; the chapter's files are listed by tree_es.pipeline (Plan.paper_files).
from tree_es.study.paper import build as _build
from tree_es.study.switches import SWITCH_EPISODES, SWITCH_EPISODES_LONG

LATEX_PACKAGES = " ".join(_build.LATEX_PACKAGES)
LATEX_INSTALL = f"apt-get install -y --no-install-recommends {LATEX_PACKAGES}"
PAPER = config["paper"]
# The default target makes the chapter's sources and rollouts; the PDF too where LaTeX is
# installed (the explicit `paper` target insists on it: latex_or_stop below).
LATEX_READY = not _build.latex_missing()


def latex_or_stop(wildcards):
    """Input function of the paper rule; stops when LaTeX is absent, before any job runs.

    Snakemake calls input functions while it builds the DAG, and only for jobs it needs, so
    this fires exactly when the PDF is wanted (the `paper` target, paper/thesis.pdf, or a
    target that depends on it), whatever the command line looks like.
    """
    if _build.latex_missing():
        raise WorkflowError(
            f"the paper target needs {' and '.join(_build.latex_missing())}, which are not installed; "
            f"install them with:\n    {LATEX_INSTALL}"
        )
    return []


if not LATEX_READY:
    logger.warning(
        f"paper/thesis.pdf is not part of the default target: {' and '.join(_build.latex_missing())} "
        f"not installed ({LATEX_INSTALL})"
    )
