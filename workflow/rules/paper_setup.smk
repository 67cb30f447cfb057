# Settings, checks and target lists of the thesis stage (no rules; workflow/rules/paper.smk
# includes it): config["paper"] with its defaults, LaTeX detection, and the files the
# chapter needs.
from tree_es import paper as _paper

LATEX_PACKAGES = " ".join(_paper.LATEX_PACKAGES)
LATEX_INSTALL = f"apt-get install -y --no-install-recommends {LATEX_PACKAGES}"

PAPER_DEFAULTS = {
    "rollout_frames": 5,  # frames of the filmstrip, evenly spaced over the episode
    "gif_frames": 60,  # frames of the GIF at most (it is thinned further to stay < 3 MB)
    "gif_fps": 15,  # GIF playback speed
}


def _paper_config():
    """config["paper"] over the defaults; an unknown key or a bad value stops the workflow."""
    given = dict(config.get("paper") or {})
    unknown = sorted(set(given) - set(PAPER_DEFAULTS))
    if unknown:
        raise WorkflowError(
            f"config paper: unknown key(s) {', '.join(unknown)}; allowed: {', '.join(PAPER_DEFAULTS)}"
        )
    out = {**PAPER_DEFAULTS, **given}
    for key in ("rollout_frames", "gif_frames"):
        if not isinstance(out[key], int) or isinstance(out[key], bool) or out[key] < 2:
            raise WorkflowError(f"config paper: {key} must be an integer >= 2, got {out[key]!r}")
    if not isinstance(out["gif_fps"], (int, float)) or not out["gif_fps"] > 0:
        raise WorkflowError(f"config paper: gif_fps must be a number > 0, got {out['gif_fps']!r}")
    return out


PAPER = _paper_config()


# Fail before any training job when the PDF is asked for and LaTeX is absent. Snakemake
# learns its targets only after the Snakefile is read, so look at the command line.
import sys as _sys

if {"paper", "paper/thesis.pdf"} & set(_sys.argv[1:]) and _paper.latex_missing():
    raise WorkflowError(
        f"the paper target needs {' and '.join(_paper.latex_missing())}, which are not installed; "
        f"install them with:\n    {LATEX_INSTALL}"
    )

# The default target makes the chapter's sources and rollouts; the PDF too where LaTeX is
# installed (the explicit `paper` target insists on it, see above).
PAPER_TARGETS += [
    "paper/generated/numbers.tex",
    "paper/generated/results_sections.tex",
    "paper/generated/setup_envs.tex",
]
if _paper.latex_missing():
    logger.warning(
        f"paper/thesis.pdf is not part of the default target: {' and '.join(_paper.latex_missing())} "
        f"not installed ({LATEX_INSTALL})"
    )
else:
    PAPER_TARGETS.append("paper/thesis.pdf")

PAPER_CODE = source_hash("paper.py", "stats.py")
ROLLOUT_CODE = source_hash("rollout.py")


def rollout_files(ext=("pdf", "png", "gif")):
    """The rollout pictures of every env of the table."""
    return [f"paper/figures/rollout_{slug}.{e}" for slug in SLUGS for e in ext]


PAPER_TARGETS += rollout_files()


def chapter_figures(wildcards=None):
    """Every PDF figure the chapter may show: the pipeline's and the rollout filmstrips."""
    return [f for f in figure_files() if f.endswith(".pdf")] + rollout_files(("pdf",))


def chapter_tables(wildcards=None):
    """Every LaTeX table of paper/tables."""
    return [t for t in table_files() if t.startswith("paper/tables/") and t.endswith(".tex")]


def rollout_category(wildcards):
    """Report category of a rollout: the environment's readable name, as for its figures."""
    return ENV_NAME[wildcards.slug]
