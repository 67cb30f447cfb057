# Shared by every stage: validate the config and the experiments table once, at load time,
# and build the targets of all other rules from the table's rows (STYLE.md 5 and 6).
import math
import os
import re
from pathlib import Path

from snakemake.exceptions import WorkflowError
from snakemake.utils import validate
from tree_es.config import ConfigError
from tree_es.experiments import env_display, load_experiments, runs, stale_runs
from tree_es.policy import allow_import
from tree_es.safeio import load_yaml
from tree_es.validate import check_under
from tree_es.study.codehash import code_hash
from tree_es.study.figures import env_runs, figure_stems
from tree_es.study.tables import TABLES, growth_slugs

# The config files read again as data before the schema walks them: bounded, regular files,
# YAML without aliases (an alias bomb would make the validation below spin).
try:
    for _configfile in workflow.configfiles:
        load_yaml(_configfile)
except ConfigError as err:
    raise WorkflowError(str(err)) from None

validate(config, "../schemas/config.schema.yaml")

# The modules the tables' module:Env-v0 ids may import, here and in every job this starts.
try:
    allow_import(config["allow_import"])
except ConfigError as err:
    raise WorkflowError(str(err)) from None

# The generated row schema (from TrainConfig; python tools/config_docs.py), an input of the
# rules that read the table, relative to the working directory so they see the same path.
EXPERIMENTS_SCHEMA = os.path.relpath(os.path.join(workflow.basedir, "workflow/schemas/experiments.schema.yaml"))
try:
    # the one check of the table, by TrainConfig's Specs; the schema is not validated again
    EXPERIMENTS = load_experiments(config["experiments"])
except ConfigError as err:
    # stop before any job, with only the message (each line names file, row and column)
    raise WorkflowError(f"the experiments table is invalid:\n{err}") from None


def _shipped_tables():
    """config["shipped"]: tables reported but never trained here (the main table excepted)."""
    main = os.path.normpath(config["experiments"])
    return [p for p in dict.fromkeys(config.get("shipped", [])) if os.path.normpath(p) != main]


def _load_shipped(paths):
    """The rows of the shipped tables; names must differ from the main table's and each other's."""
    owner = {e.name: config["experiments"] for e in EXPERIMENTS}
    out = []
    for path in paths:
        try:
            rows = load_experiments(path)
        except ConfigError as err:
            raise WorkflowError(f"the shipped experiments table is invalid:\n{err}") from None
        for e in rows:
            if e.name in owner:
                raise WorkflowError(
                    f"experiment {e.name!r} is in both {owner[e.name]} and {path} (shipped); experiment "
                    "names must be unique across the main and shipped tables, since they name the run folders"
                )
            owner[e.name] = path
        out += rows
    return out


SHIPPED_TABLES = _shipped_tables()
SHIPPED = _load_shipped(SHIPPED_TABLES)
# shipped runs are never retrained here: one whose row changed since would be reported with
# settings it was not trained with, so stop before any job and name it
if _stale := stale_runs(SHIPPED):
    raise WorkflowError(
        "shipped runs were trained with other settings than their rows give now; restore the row, "
        "or retrain them (with their table as `experiments`):\n" + "\n".join(_stale)
    )
SHIPPED_RUNS = runs(SHIPPED)
# Shipped rows with at least one run folder: they get figures, tables and rollouts; the
# others only their lines in results/missing.csv (and the chapter's missing-runs notes).
SHIPPED_PRESENT = [e for e in SHIPPED if any(os.path.exists(f"results/runs/{n}/seed{s}/run.json") for n, s in e.runs())]
EXPERIMENT = {e.name: e for e in EXPERIMENTS}  # the trained rows: only these have train jobs
RUNS = runs(EXPERIMENTS)
REPORTED = [*EXPERIMENTS, *SHIPPED_PRESENT]  # every row the chapter reports
SLUGS = list(dict.fromkeys(e.slug for e in REPORTED))
ENV_NAME = {e.slug: env_display(e.config.env, e.config.env_kwargs) for e in REPORTED}


def _alternatives(values):
    return "|".join(re.escape(v) for v in values)


wildcard_constraints:
    experiment=_alternatives(EXPERIMENT),
    seed=r"\d+",
    slug=_alternatives(SLUGS),


RUN_DIR = "results/runs/{experiment}/seed{seed}"
RUN_FILES = ("log.csv", "tree.json", "eval.csv", "run.json")


def run_dir(experiment, seed):
    return RUN_DIR.format(experiment=experiment, seed=seed)


def run_files(wildcards=None):
    """Every run folder file of the table, or with partial=true only the runs that exist;
    of the shipped tables always only the runs that exist (they are never trained here)."""
    out = []
    for (experiment, seed), shipped in [*((r, False) for r in RUNS), *((r, True) for r in SHIPPED_RUNS)]:
        folder = run_dir(experiment, seed)
        if (config["partial"] or shipped) and not os.path.exists(f"{folder}/run.json"):
            continue
        files = [f"{folder}/{name}" for name in RUN_FILES]
        out += [f for f in files if os.path.exists(f)] if shipped else files  # aggregate names the gaps
    return out


def run_config(wildcards):
    """The TrainConfig of one run, as the dict train.py rebuilds it from."""
    experiment = EXPERIMENT[wildcards.experiment]
    seeds = [seed for _, seed in experiment.runs()]
    if int(wildcards.seed) not in seeds:
        raise WorkflowError(
            f"{wildcards.experiment} has seeds {seeds[0]}..{seeds[-1]} in {config['experiments']}, "
            f"not seed {wildcards.seed}"
        )
    return experiment.run_config(int(wildcards.seed)).to_dict()


def train_runtime(wildcards, threads):
    """Minutes a run may take: its step budget over the measured steps/s, with a margin."""
    cfg = EXPERIMENT[wildcards.experiment].config
    speeds = config["train"]["steps_per_second"]
    speed = speeds.get(cfg.env, speeds.get("default", 10000)) * threads
    steps = cfg.max_env_steps or 10_000_000
    seconds = steps / speed * config["train"]["runtime_factor"] + 60
    return max(2, math.ceil(seconds / 60))


# Study rules rerun when the code they run changes, through a param: the hash of the entry
# module and of every tree_es module it imports (tree_es.study.codehash).
AGGREGATE_CODE = code_hash("tree_es.study.aggregate")
FIGURE_CODE = code_hash("tree_es.study.figures")
TABLE_CODE = code_hash("tree_es.study.tables")


def expected_runs():
    """(experiment, seed, slug, label, role) of every run the main and shipped tables ask for."""
    rows = {e.name: e for e in [*EXPERIMENTS, *SHIPPED]}
    return [
        {"experiment": e, "seed": s, "slug": rows[e].slug, "label": rows[e].label, "role": rows[e].role}
        for e, s in [*RUNS, *SHIPPED_RUNS]
    ]


# ---- targets --------------------------------------------------------------------------------
AGGREGATES = ["results/summary.csv", "results/curves.csv", "results/missing.csv"]


def figure_files():
    """Every figure (PDF and PNG) the table's environments and models call for (the registry)."""
    return [f"paper/figures/{stem}.{ext}" for stem in figure_stems(env_runs(REPORTED)) for ext in ("pdf", "png")]


GROWTH_SLUGS = growth_slugs(REPORTED)


def table_files():
    """Every table the table's environments call for."""
    files = [f"paper/tables/results_{slug}.tex" for slug in SLUGS]
    files += [f"paper/tables/growth_{slug}.tex" for slug in GROWTH_SLUGS]
    files += [f"paper/tables/{name}.tex" for name in TABLES] + ["results/summary.md"]
    return files


FIGURE_OPTIONS = {"grid_points": config["figures"]["grid_points"], "dpi": config["figures"]["dpi"], **config["stats"]}
"""tree_es.study.figures.FigureOptions of every figure rule."""


def env_category(wildcards):
    """Report category of an environment's figures: its readable name."""
    return ENV_NAME[wildcards.slug]


def run_targets():
    return [f"{run_dir(e, s)}/run.json" for e, s in RUNS]


# Every file the table's rows name stays under the output folders (slugs are built from a
# whitelist, so this only fails if that ever breaks): tree_es.validate.check_under.
try:
    check_under([*run_targets(), *figure_files(), *table_files()], ("results", "paper", "logs"))
except ConfigError as err:
    raise WorkflowError(str(err)) from None


# ---- --keep-going: draw from the runs that exist --------------------------------------------
def draw_partial_results():
    """After failed jobs under --keep-going, aggregate, draw and tabulate the existing runs.

    Snakemake drops every job downstream of a failed one, so a crashed training run would
    leave no summary, figures or tables. This starts a second Snakemake with partial=true
    (aggregate reads only existing run folders; nothing trains) for the `figures` and
    `tables` targets; results/missing.csv and the figure notes name the missing runs.
    """
    import subprocess
    import sys

    import yaml

    if config["partial"] or not workflow.execution_settings.keep_going:
        return
    done = [run for run in RUNS if os.path.exists(f"{run_dir(*run)}/run.json")]
    if len(done) in (0, len(RUNS)):
        return  # nothing to draw, or the failure was not a training run
    logger.warning(
        f"{len(RUNS) - len(done)} of {len(RUNS)} training runs failed or did not run; "
        "drawing figures and tables from the others (see results/missing.csv)"
    )
    os.makedirs(".snakemake", exist_ok=True)
    with open(".snakemake/partial_config.yaml", "w") as f:
        yaml.safe_dump({**config, "partial": True}, f)
    subprocess.run(
        [
            sys.executable,
            "-m",
            "snakemake",
            "--snakefile",
            workflow.main_snakefile,
            "--cores",
            str(workflow.cores),
            "--nolock",
            "--keep-going",
            "--configfile",
            ".snakemake/partial_config.yaml",
            "--",
            "figures",
            "tables",
        ],
        check=False,
    )
