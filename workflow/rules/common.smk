# Shared by every stage: validate the config and the experiments tables once, at load time,
# and plan the targets of all other rules from the tables' rows (STYLE.md 5 and 6). What runs
# and files a config implies is decided by tree_es.pipeline (tested in tests/test_pipeline.py).
import os

from snakemake.exceptions import WorkflowError
from snakemake.utils import validate
from tree_es import pipeline
from tree_es.config import ConfigError
from tree_es.policy import allow_import

try:
    pipeline.check_config_files(workflow.configfiles)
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
    # stops before any job, with only the message (each line names file, row and column)
    PLAN = pipeline.plan(config)
    PLAN.check_paths()
except ConfigError as err:
    raise WorkflowError(str(err)) from None


wildcard_constraints:
    experiment=pipeline.alternatives(PLAN.experiment),
    seed=r"\d+",
    slug=pipeline.alternatives(PLAN.slugs),


def env_category(wildcards):
    """Report category of an environment's figures, rollouts and readouts: its readable name."""
    return PLAN.env_name(wildcards.slug)
