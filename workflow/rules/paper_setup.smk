# Settings, checks and target lists of the thesis stage (no rules; workflow/rules/paper.smk
# includes it): config["paper"] (its keys, bounds and defaults are in
# workflow/schemas/config.schema.yaml), LaTeX detection, and the files the chapter needs.
from tree_es.study.paper import build as _build
from tree_es.study.switches import SWITCH_EPISODES, SWITCH_EPISODES_LONG

LATEX_PACKAGES = " ".join(_build.LATEX_PACKAGES)
LATEX_INSTALL = f"apt-get install -y --no-install-recommends {LATEX_PACKAGES}"
PAPER = config["paper"]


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


# The default target makes the chapter's sources and rollouts; the PDF too where LaTeX is
# installed (the explicit `paper` target insists on it: latex_or_stop above).
PAPER_TARGETS += [
    "paper/generated/numbers.tex",
    "paper/generated/results_sections.tex",
    "paper/generated/setup_envs.tex",
]
if _build.latex_missing():
    logger.warning(
        f"paper/thesis.pdf is not part of the default target: {' and '.join(_build.latex_missing())} "
        f"not installed ({LATEX_INSTALL})"
    )
else:
    PAPER_TARGETS.append("paper/thesis.pdf")

NUMBERS_CODE = code_hash("tree_es.study.paper.numbers")
SECTIONS_CODE = code_hash("tree_es.study.paper.sections")
ROLLOUT_CODE = code_hash("tree_es.study.rollout")
READOUT_CODE = code_hash("tree_es.study.readout")
SWITCHES_CODE = code_hash("tree_es.study.switches")


def rollout_files(ext=("pdf", "png", "gif")):
    """The rollout pictures of every env of the table."""
    return [f"paper/figures/rollout_{slug}.{e}" for slug in SLUGS for e in ext]


PAPER_TARGETS += rollout_files()


TREE_SLUGS = [slug for slug, env in env_runs(REPORTED).items() if env.trees]


SWITCHES_TABLE = "paper/tables/switches.tex"  # what differs between the model classes, all envs


def readout_files():
    """The best tree's rules table and tree-and-rollout GIF of every env with tree runs, and
    the switch table of all envs (SWITCHES_TABLE), all read off replayed test episodes."""
    return (
        [f"paper/tables/rules_{slug}.tex" for slug in TREE_SLUGS]
        + [f"paper/figures/animation_{slug}.gif" for slug in TREE_SLUGS]
        + ([SWITCHES_TABLE] if SLUGS else [])
    )


PAPER_TARGETS += readout_files()


def chapter_figures(wildcards=None):
    """Every PDF figure the chapter may show: the pipeline's and the rollout filmstrips."""
    return [f for f in figure_files() if f.endswith(".pdf")] + rollout_files(("pdf",))


def chapter_tables(wildcards=None):
    """Every LaTeX table of paper/tables (the best trees' rules and the switch table included)."""
    tables = [t for t in table_files() if t.startswith("paper/tables/") and t.endswith(".tex")]
    return tables + [f for f in readout_files() if f.endswith(".tex")]


def rollout_category(wildcards):
    """Report category of a rollout: the environment's readable name, as for its figures."""
    return ENV_NAME[wildcards.slug]
