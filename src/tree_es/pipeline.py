"""The workflow's plan (docs/pipeline.md): the runs a config asks for and every file its rules
make, as plain data, so that the Snakemake files only declare rules and call this module.

`plan(config)` reads the main experiments table and the shipped ones once, checks them (names
unique across tables; shipped runs trained with their rows' settings,
`tree_es.experiments.stale_runs`) and notes which run-folder files exist. The `Plan` it
returns answers every question of the rules: the runs and their files (all of them, or those
that exist: `partial=true`, and always for shipped runs), what each aggregate expects, the
target list of every stage, each per environment, and the code hashes that rerun the study
rules when their code changes (`code`). Each environment has its own aggregates
(results/envs/{slug}/), which its figures, tables, rollouts and readouts read, so a new or
edited row redraws only its own environment; results/summary.csv, curves.csv and missing.csv
hold every run for the files drawn across environments. Paths are relative to Snakemake's
working directory (the repository root).
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .config import ConfigError
from .experiments import Experiment, env_display, load_experiments, runs, stale_runs
from .safeio import load_yaml
from .study.codehash import code_hash
from .study.figures import FigureKind, env_runs, figure_stems
from .study.table_registry import TABLES, TableKind
from .validate import check_under

RUNS_DIR = "results/runs"
RUN_DIR = RUNS_DIR + "/{experiment}/seed{seed}"
RUN_FILES = ("log.csv", "tree.json", "eval.csv", "run.json")
AGGREGATES = ("summary", "curves", "missing")
ACROSS = "results/{name}.csv"  # every run: the files drawn across environments
PER_ENV = "results/envs/{slug}/{name}.csv"  # one environment's runs: everything drawn per env
OUTPUT_ROOTS = ("results", "paper", "logs")
SWITCHES_TABLE = "paper/tables/switches.tex"  # what differs between the model classes, all envs
PRIMARY_FAMILY = "config/primary.yaml"  # the pre-registered primary comparisons (tree_es.study.primary)
RANDOM_POLICY = "results/random_policy.csv"  # the aggregate's fixed 0 per env (tree_es.study.anchors)
CHAPTER = ("paper/generated/numbers.tex", "paper/generated/results_sections.tex", "paper/generated/setup_envs.tex")
THESIS_PDF = "paper/thesis.pdf"

CODE = {
    "aggregate": "tree_es.study.aggregate",
    "figures": "tree_es.study.figures",
    "tables": "tree_es.study.table_registry",
    "numbers": "tree_es.study.paper.numbers",
    "sections": "tree_es.study.paper.sections",
    "rollout": "tree_es.study.rollout",
    "readout": "tree_es.study.readout",
    "switches": "tree_es.study.switches",
}
"""Study stage -> the entry module whose code (with every tree_es module it imports) its rules
carry as a param, so that they rerun when it changes."""


def code(stage: str) -> str:
    """The code hash of a study stage (`CODE`; tree_es.study.codehash)."""
    return code_hash(CODE[stage])


def check_config_files(paths: Iterable[str | Path]) -> None:
    """Read each config file again as data (bounded, regular, YAML without aliases) before the
    schema walks it, so an alias bomb stops here; raises ConfigError."""
    for path in paths:
        load_yaml(path)


def run_dir(experiment: str, seed: int) -> str:
    """The run folder of one run: results/runs/{experiment}/seed{seed}."""
    return RUN_DIR.format(experiment=experiment, seed=seed)


def runs_folder(files: Sequence[str | Path]) -> str:
    """The folder holding the run folders of these run files ({folder}/{experiment}/seed{n}/{file}),
    RUNS_DIR for none; the readers of run folders take it from their declared inputs."""
    folders = {Path(f).parent.parent.parent.as_posix() for f in files}
    if len(folders) > 1:
        raise ValueError(f"run files from several folders: {', '.join(sorted(folders))}")
    return folders.pop() if folders else RUNS_DIR


def alternatives(values: Iterable[str]) -> str:
    """A regex matching exactly these values (a wildcard constraint); none: one that matches
    nothing (Snakemake takes an empty constraint for no constraint)."""
    return "|".join(re.escape(v) for v in values) or "(?!)"


def _shipped_paths(config: Mapping[str, Any]) -> list[str]:
    main = os.path.normpath(config["experiments"])
    return [p for p in dict.fromkeys(config.get("shipped", [])) if os.path.normpath(p) != main]


def _load_shipped(paths: Sequence[str], main: Sequence[Experiment], main_path: str) -> list[Experiment]:
    owner = {e.name: main_path for e in main}
    out = []
    for path in paths:
        try:
            rows = load_experiments(path)
        except ConfigError as err:
            raise ConfigError(f"the shipped experiments table is invalid:\n{err}") from None
        for e in rows:
            if e.name in owner:
                raise ConfigError(
                    f"experiment {e.name!r} is in both {owner[e.name]} and {path} (shipped); experiment "
                    "names must be unique across the main and shipped tables, since they name the run folders"
                )
            owner[e.name] = path
        out += rows
    return out


def plan(config: Mapping[str, Any]) -> Plan:
    """The plan of a validated Snakemake config, with paths relative to the working directory.

    Raises ConfigError naming the problem: an invalid table (file, line, column), a name in
    two tables, or shipped runs trained with other settings than their rows give now.
    """
    try:
        experiments = load_experiments(config["experiments"])
    except ConfigError as err:
        raise ConfigError(f"the experiments table is invalid:\n{err}") from None
    shipped_tables = _shipped_paths(config)
    shipped = _load_shipped(shipped_tables, experiments, config["experiments"])
    # shipped runs are never retrained here: one whose row changed since would be reported with
    # settings it was not trained with
    if stale := stale_runs(shipped, RUNS_DIR):
        raise ConfigError(
            "shipped runs were trained with other settings than their rows give now; restore the row, "
            "or retrain them (with their table as `experiments`):\n" + "\n".join(stale)
        )
    files = [f"{run_dir(e, s)}/{name}" for e, s in runs([*experiments, *shipped]) for name in RUN_FILES]
    present = frozenset(f for f in files if os.path.exists(f))
    return Plan(dict(config), tuple(experiments), tuple(shipped_tables), tuple(shipped), present)


@dataclass(frozen=True)
class Plan:
    """What a config asks the workflow for; paths are relative to the working directory."""

    config: Mapping[str, Any]  # the validated Snakemake config
    experiments: tuple[Experiment, ...]  # the main table's rows: only these are trained here
    shipped_tables: tuple[str, ...]  # tables reported but never trained here
    shipped: tuple[Experiment, ...]  # their rows
    present: frozenset[str]  # the run-folder files of both that existed when planned

    # ---- rows and runs ----------------------------------------------------------------------
    @property
    def partial(self) -> bool:
        """Draw from the run folders that exist, never train (config partial: true, or the
        text "true" that `--config partial=true` gives)."""
        return self.config["partial"] in (True, "true")

    def exists(self, experiment: str, seed: int) -> bool:
        """Whether the run has a run.json (when planned)."""
        return f"{run_dir(experiment, seed)}/run.json" in self.present

    @property
    def reported(self) -> list[Experiment]:
        """Every row the chapter reports: the main table's and the shipped rows with a run."""
        return [*self.experiments, *(e for e in self.shipped if any(self.exists(*r) for r in e.runs()))]

    @property
    def slugs(self) -> list[str]:
        """The reported environments, in table order."""
        return list(dict.fromkeys(e.slug for e in self.reported))

    def env_name(self, slug: str) -> str:
        """The readable name of a reported environment (its report category)."""
        e = next(e for e in self.reported if e.slug == slug)
        return env_display(e.config.env, e.config.env_kwargs)

    @property
    def growth_slugs(self) -> list[str]:
        """The reported environments with growth variants (rows with role growth)."""
        return list(dict.fromkeys(e.slug for e in self.reported if e.role == "growth"))

    @property
    def tree_slugs(self) -> list[str]:
        """The reported environments with tree runs (their readouts)."""
        return [slug for slug, env in env_runs(self.reported).items() if env.trees]

    @property
    def experiment(self) -> dict[str, Experiment]:
        """The trained rows by name: the train rule's experiments (none with partial=true, so
        that no train job can be scheduled, not even for a run folder that looks stale)."""
        return {} if self.partial else {e.name: e for e in self.experiments}

    def _rows(self, slug: str | None) -> list[tuple[Experiment, bool]]:
        rows = [*((e, False) for e in self.experiments), *((e, True) for e in self.shipped)]
        return [(e, shipped) for e, shipped in rows if slug is None or e.slug == slug]

    def run_files(self, slug: str | None = None) -> list[str]:
        """The run-folder files the aggregate of `slug` (None: of every env) reads: every
        file of the main table's runs (with partial=true those of the runs that exist), and
        the files that exist of the shipped runs that exist (they are never trained here)."""
        out = []
        for e, shipped in self._rows(slug):
            for name, seed in e.runs():
                if (self.partial or shipped) and not self.exists(name, seed):
                    continue
                files = [f"{run_dir(name, seed)}/{f}" for f in RUN_FILES]
                out += [f for f in files if f in self.present] if shipped else files
        return out

    def expected(self, slug: str | None = None) -> list[dict[str, Any]]:
        """Every run the aggregate of `slug` (None: of every env) expects, as
        tree_es.study.aggregate.aggregate takes them (missing ones go to missing.csv)."""
        return [
            {"experiment": n, "seed": s, "slug": e.slug, "label": e.label, "role": e.role, "path": run_dir(n, s)}
            for e, _ in self._rows(slug)
            for n, s in e.runs()
        ]

    # ---- rule settings ----------------------------------------------------------------------
    def run_config(self, experiment: str, seed: int) -> dict[str, Any]:
        """The TrainConfig of one run, as the train script rebuilds it from."""
        e = self.experiment[experiment]
        seeds = [s for _, s in e.runs()]
        if seed not in seeds:
            raise ConfigError(
                f"{experiment} has seeds {seeds[0]}..{seeds[-1]} in {self.config['experiments']}, not seed {seed}"
            )
        return e.run_config(seed).to_dict()

    def train_runtime(self, experiment: str, threads: int) -> int:
        """Minutes a run may take: its step budget over the measured steps/s, with a margin."""
        cfg = self.experiment[experiment].config
        speeds = self.config["train"]["steps_per_second"]
        speed = speeds.get(cfg.env, speeds.get("default", 10000)) * threads
        steps = cfg.max_env_steps or 10_000_000
        seconds = steps / speed * self.config["train"]["runtime_factor"] + 60
        return max(2, math.ceil(seconds / 60))

    @property
    def figure_options(self) -> dict[str, Any]:
        """tree_es.study.figures.FigureOptions of every figure rule."""
        figures = self.config["figures"]
        return {
            "grid_points": figures["grid_points"],
            "dpi": figures["dpi"],
            **self.config["stats"],
            "sanity_checks": self.config["sanity_checks"],
        }

    @property
    def table_options(self) -> dict[str, Any]:
        """tree_es.study.table_registry.TableOptions of every table rule."""
        return {**self.config["stats"], "sanity_checks": self.config["sanity_checks"]}

    @property
    def random_policy_envs(self) -> list[tuple[str, str, Any]]:
        """(slug, env id, env kwargs) of every reported env: what the random policy plays."""
        return [(slug, e.config.env, e.config.env_kwargs) for slug, e in {e.slug: e for e in self.reported}.items()]

    def figure_caption(self, kind: FigureKind, slug: str | None) -> str:
        """The report caption of a figure job: its kind's, with its env's readable name."""
        return kind.report.format(env=self.env_name(slug) if slug else "every environment")

    # ---- inputs -----------------------------------------------------------------------------
    @staticmethod
    def aggregate_files(slug: str | None = None) -> dict[str, str]:
        """summary, curves and missing of one env (`{slug}` as a wildcard) or of every run (None)."""
        return {n: (PER_ENV.format(slug=slug, name=n) if slug else ACROSS.format(name=n)) for n in AGGREGATES}

    @classmethod
    def figure_inputs(cls, kind: FigureKind) -> dict[str, str]:
        """The aggregates a figure kind reads: its env's for a per-env kind, else every run's."""
        files = cls.aggregate_files("{slug}" if kind.per_env else None)
        inputs = {n: files[n] for n in AGGREGATES if n != "curves" or kind.curves}
        return {**inputs, **({"anchors": RANDOM_POLICY} if kind.anchors else {})}

    def table_inputs(self, kind: TableKind, schema: str) -> dict[str, Any]:
        """The files a table kind reads: the experiments tables and their row `schema`, or its
        env's aggregates (every run's for a kind over all environments), with the primary
        family and the random policy's returns if the kind reads them."""
        if kind.experiments:
            return {"experiments": [self.config["experiments"], *self.shipped_tables], "schema": schema}
        files = self.aggregate_files("{slug}" if kind.per_env else None)
        return {
            "summary": files["summary"],
            "missing": files["missing"],
            **({"primary": PRIMARY_FAMILY} if kind.primary else {}),
            **({"anchors": RANDOM_POLICY} if kind.anchors else {}),
        }

    # ---- targets ----------------------------------------------------------------------------
    def run_targets(self) -> list[str]:
        """run.json of every run the main table trains (none with partial=true)."""
        return [] if self.partial else [f"{run_dir(e, s)}/run.json" for e, s in runs(list(self.experiments))]

    def figure_files(self, slug: str | None = None) -> list[str]:
        """The PDF and PNG figures of one env, or (None) of every env and those across them."""
        envs = env_runs(self.reported)
        across = figure_stems({})
        stems = figure_stems(envs) if slug is None else [s for s in figure_stems({slug: envs[slug]}) if s not in across]
        return [f"paper/figures/{stem}.{ext}" for stem in stems for ext in ("pdf", "png")]

    def table_files(self, slug: str | None = None) -> list[str]:
        """The tables of one env, or (None) of every env and those across them."""
        slugs = self.slugs if slug is None else [slug]
        out = []
        for kind in TABLES.values():
            if kind.per_env:
                out += [kind.file(s) for s in slugs if kind.needs == "runs" or s in self.growth_slugs]
            elif slug is None:
                out.append(kind.file())
        return out

    def rollout_files(self, slug: str | None = None, ext: Sequence[str] = ("pdf", "png", "gif")) -> list[str]:
        """The rollout pictures of one env's best run, or (None) of every env's."""
        return [f"paper/figures/rollout_{s}.{e}" for s in (self.slugs if slug is None else [slug]) for e in ext]

    def readout_files(self, slug: str | None = None) -> list[str]:
        """The best tree's rules table and tree-and-rollout GIF of one env (if it has tree runs),
        or (None) of every such env and the switch table of all envs."""
        slugs = [s for s in self.tree_slugs if slug is None or s == slug]
        files = [f"paper/tables/rules_{s}.tex" for s in slugs] + [f"paper/figures/animation_{s}.gif" for s in slugs]
        return files + ([SWITCHES_TABLE] if slug is None and self.slugs else [])

    def env_files(self, slug: str) -> list[str]:
        """Everything drawn for one environment: figures, tables, rollouts and readouts."""
        return [*self.figure_files(slug), *self.table_files(slug), *self.rollout_files(slug), *self.readout_files(slug)]

    def chapter_figures(self) -> list[str]:
        """Every PDF figure the chapter may show: the pipeline's and the rollout filmstrips."""
        return [f for f in self.figure_files() if f.endswith(".pdf")] + self.rollout_files(ext=("pdf",))

    def chapter_tables(self) -> list[str]:
        """Every LaTeX table of paper/tables (the best trees' rules and the switch table included)."""
        files = [*self.table_files(), *self.readout_files()]
        return [t for t in files if t.startswith("paper/tables/") and t.endswith(".tex")]

    def paper_files(self, pdf: bool) -> list[str]:
        """The chapter's sources, rollouts and readouts, and paper/thesis.pdf if `pdf`."""
        return [*CHAPTER, *([THESIS_PDF] if pdf else []), *self.rollout_files(), *self.readout_files()]

    def default_targets(self, pdf: bool) -> list[str]:
        """The default target: every run, aggregate, figure, table and paper file."""
        aggregates = list(self.aggregate_files().values())
        return [*self.run_targets(), *aggregates, *self.figure_files(), *self.table_files(), *self.paper_files(pdf)]

    def check_paths(self) -> None:
        """Refuse any target outside results/, paper/ and logs/ (tree_es.validate.check_under):
        names and slugs are whitelisted, so this only fails if that ever breaks."""
        per_env = [f for slug in self.slugs for f in self.aggregate_files(slug).values()]
        check_under([*self.default_targets(pdf=True), *per_env], OUTPUT_ROOTS)
