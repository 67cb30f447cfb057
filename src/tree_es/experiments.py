"""The experiments table: one row per experiment, run with `seeds` seeds (thesis ch. 3).

The pipeline reads a TSV table (config/experiments.tsv) whose columns are `experiment`,
`seeds` and any field of `TrainConfig`. `load_experiments` is the one check of the table,
before any job: every cell is parsed and checked by its column's `Spec` (tree_es.config:
type, allowed values, bounds), every row through `TrainConfig.from_dict` (whose defaults
fill missing columns and empty cells), env ids and keyword arguments against Gymnasium
(`policy.check_env`), names for duplicates and env slugs for collisions. Every problem is
reported at once, each naming the file, the line, the experiment and the column, and what
is allowed. The row schema (workflow/schemas/experiments.schema.yaml) and the column table
of config/README.md are generated from the same Specs (`python tools/config_docs.py`).

Environments with keyword arguments (BipedalWalker-v3 with {"hardcore": true}) are told apart
by `env_slug`, which names their figures and tables.
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import json
import math
import os
import re
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

from .config import ConfigError, Spec, TrainConfig, parse_env_kwargs, specs

NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9_.-]*$"
#: longest experiment name: a folder name, and within 255 bytes with what is added to it
#: (a run folder's temporary ``.<name>.new-<pid>`` beside it when trained with --out)
NAME_MAX = 200
TABLE_ONLY = {
    "experiment": Spec(
        "experiment",
        "name",
        "unique name of the row; the run folders are results/runs/{experiment}/seed{seed}",
        pattern=NAME_PATTERN,
        max_len=NAME_MAX,
    ),
    "seeds": Spec(
        "seeds", "int", "number of seeds; the row runs with seeds first_seed, first_seed + 1, ...", ge=1, le=1000
    ),
    "first_seed": Spec(
        "first_seed",
        "int",
        "the row's first seed (default 100: reported seeds are 100-999, "
        'tuning seeds 1000 and up; docs/decisions.md, "Seeds")',
        default=100,
        ge=0,
    ),
    "role": Spec(
        "role",
        "choice",
        "model: a row of the study's comparison; growth: a growth variant of an env's tree row, "
        "reported only in that env's growth comparison (docs/paper.md)",
        default="model",
        choices=("model", "growth"),
    ),
}
#: reported runs use seeds FIRST_SEED .. TUNING_SEEDS - 1; every setting is chosen on runs with
#: seeds from TUNING_SEEDS up, which no reported table may use (docs/decisions.md, "Seeds")
FIRST_SEED = 100
TUNING_SEEDS = 1000
REQUIRED = ("experiment", "env", "model", "seeds")


def columns() -> dict[str, Spec]:
    """Column name -> Spec of every column the table may have, in documentation order."""
    fields = {name: s for name, s in specs().items() if s.column}
    order = ["experiment", "seeds", "first_seed", "role", "env", "env_kwargs", "wrappers"]
    return {**{k: TABLE_ONLY.get(k) or fields[k] for k in order}, **{k: s for k, s in fields.items() if k not in order}}


@dataclass(frozen=True)
class Experiment:
    """One row of the table: a name, a seed count and the run configuration (seed 0)."""

    name: str
    seeds: int
    config: TrainConfig
    line: int
    source: str
    first_seed: int = FIRST_SEED
    role: str = "model"  # "growth": reported only in the env's growth comparison

    @property
    def label(self) -> str:
        """Model label used in figures and tables: tree/linear, linear, mlp, ..."""
        return self.config.label

    @property
    def slug(self) -> str:
        """File-name part of the row's environment (with its keyword arguments)."""
        return env_slug(self.config.env, self.config.env_kwargs)

    def run_config(self, seed: int) -> TrainConfig:
        """The configuration of the run with this seed."""
        return dataclasses.replace(self.config, seed=int(seed))

    def runs(self) -> list[tuple[str, int]]:
        """(experiment, seed) of every run of the row."""
        return [(self.name, s) for s in range(self.first_seed, self.first_seed + self.seeds)]


# ---- names ----------------------------------------------------------------------------------
_SAFE = re.compile(r"[^A-Za-z0-9.-]")
_PLAIN_ENV = re.compile(r"^[A-Za-z0-9][A-Za-z0-9.-]*(/[A-Za-z0-9][A-Za-z0-9.-]*)?$")
_PLAIN_KEY = re.compile(r"^[A-Za-z0-9]+(_[A-Za-z0-9]+)*$")
_PLAIN_NUMBER = re.compile(r"^-?[0-9]+(\.[0-9]+)?$")


def env_slug(env: str, env_kwargs: Any = None) -> str:
    """File-name part of an environment: its id, plus ``_key-value`` per keyword argument.

    ``BipedalWalker-v3`` with ``{"hardcore": true}`` -> ``BipedalWalker-v3_hardcore-true``.
    Only letters, digits, ``.``, ``-`` and ``_`` appear; when the readable form could be
    ambiguous (a string or nested value, a key or id outside that alphabet, e.g.
    ``{"hardcore": "false"}`` or ``mod:Env-v0``), a short hash of the exact id and kwargs
    is appended, so distinct environments never share a slug.
    """
    kwargs = _as_kwargs(env_kwargs)
    out = _SAFE.sub("-", env.replace("/", "-"))
    plain = bool(_PLAIN_ENV.match(env))
    for key, value in sorted(kwargs.items()):
        text = json.dumps(value)
        plain = (
            plain
            and bool(_PLAIN_KEY.match(key))
            and (isinstance(value, bool) or (isinstance(value, (int, float)) and bool(_PLAIN_NUMBER.match(text))))
        )
        out += f"_{_SAFE.sub('-', key)}-{_SAFE.sub('-', text.replace(chr(34), '').replace(' ', ''))}"
    if not plain:
        exact = json.dumps([env, kwargs], sort_keys=True)
        out = out[:80] + "_h" + hashlib.sha256(exact.encode()).hexdigest()[:8]
    return out


def env_display(env: str, env_kwargs: Any = None) -> str:
    """Readable name of an environment: its id, with its keyword arguments if any."""
    kwargs = _as_kwargs(env_kwargs)
    if not kwargs:
        return env
    return f"{env} ({', '.join(f'{k}={json.dumps(v)}' for k, v in sorted(kwargs.items()))})"


def _as_kwargs(env_kwargs: Any) -> dict:
    if isinstance(env_kwargs, dict):
        return env_kwargs
    if env_kwargs is None or (isinstance(env_kwargs, float) and math.isnan(env_kwargs)):
        return {}
    return parse_env_kwargs(str(env_kwargs))


# ---- reading the table ----------------------------------------------------------------------
def read_text(path: str | Path, what: str = "experiments table") -> str:
    """A table's text: a regular file of at most `safeio.TABLE_BYTES`, UTF-8 with or without a
    byte-order mark; other encodings refused."""
    from .safeio import TABLE_BYTES, decode, read_bytes

    path = Path(path)
    if not path.exists() and not path.is_symlink():
        raise ConfigError(f"{path}: {what} not found (set it with --config experiments=PATH)")
    return decode(read_bytes(path, TABLE_BYTES, what), path, what)


def read_rows(path: str | Path) -> tuple[int, list[str], list[tuple[int, list[str]]]]:
    """The header's line number, the header and (line number, cells) of every row of a TSV;
    blank lines and lines starting with '#' are skipped."""
    text = read_text(path)
    if "\x00" in text:
        raise ConfigError(f"{path}: contains NUL bytes; not a text table")
    rows: list[tuple[int, list[str]]] = []
    header: list[str] | None = None
    header_line = 0
    for lineno, line in enumerate(text.splitlines(), 1):
        cells = next(csv.reader([line], delimiter="\t", quoting=csv.QUOTE_NONE), [])
        if not cells or not "".join(cells).strip() or cells[0].lstrip().startswith("#"):
            continue
        cells = [c.strip() for c in cells]
        if header is None:
            header, header_line = cells, lineno
        else:
            rows.append((lineno, cells))
    if header is None:
        raise ConfigError(f"{path}: the experiments table is empty (it needs a header line)")
    return header_line, header, rows


def load_experiments(path: str | Path, check_envs: bool = True, allow_import: Iterable[str] = ()) -> list[Experiment]:
    """Parse and check an experiments table; raises one ConfigError listing every problem.

    A row whose env is ``module:Env-v0`` is refused, before anything is imported, unless the
    module is in `allow_import` (the workflow config's `allow_import`) or allowed already
    (`policy.allow_import`)."""
    from .policy import allowing, import_refusal

    with allowing(allow_import):
        return _load_experiments(Path(path), check_envs, import_refusal)


def _load_experiments(path: Path, check_envs: bool, import_refusal: Callable[..., str]) -> list[Experiment]:
    path = Path(path)
    props = columns()
    header_line, header, rows = read_rows(path)
    _check_header(header, props, f"{path}, line {header_line} (header)")
    if not rows:
        raise ConfigError(f"{path}: the experiments table has no rows")
    problems: list[str] = []
    experiments: list[Experiment] = []
    seen: dict[str, int] = {}
    slugs: dict[str, tuple[str, Any, int]] = {}
    for lineno, cells in rows:
        name = dict(zip(header, cells)).get("experiment", "")
        where = f"{path}, line {lineno} (experiment {name!r})"
        if len(cells) != len(header):
            problems.append(f"{where}: {len(cells)} cells for {len(header)} columns (a missing or extra tab?)")
            continue
        record, row_problems = _parse_row(dict(zip(header, cells)), props, where)
        if name in seen:
            row_problems.append(
                f"{where}, column experiment: duplicate name (first on line {seen[name]}); names must be unique"
            )
        elif name:
            seen[name] = lineno
        refusal = import_refusal(record.get("env", ""), ALLOW_HINT)
        if refusal:
            row_problems.append(f"{where}, column env: {refusal}")
        if row_problems:
            problems += row_problems
            continue
        experiment = _experiment(record, props, where, lineno, path, check_envs, slugs, problems)
        if experiment is not None:
            experiments.append(experiment)
    if problems:
        raise ConfigError("\n".join(problems))
    return experiments


def _check_header(header: list[str], props: dict[str, Spec], at: str) -> None:
    """Every problem of the header row at once: unknown, missing and repeated columns."""
    problems: list[str] = []
    unknown = [c for c in header if c not in props]
    if unknown:
        problems.append(f"{at}: unknown column(s) {', '.join(unknown)}; allowed: {', '.join(props)}")
    missing = [c for c in REQUIRED if c not in header]
    if missing:
        problems.append(f"{at}: missing required column(s) {', '.join(missing)}")
    duplicated = sorted({c for c in header if header.count(c) > 1})
    if duplicated:
        problems.append(f"{at}: column(s) {', '.join(duplicated)} appear more than once")
    if problems:
        raise ConfigError("\n".join(problems))


def _experiment(
    record: dict[str, Any],
    props: dict[str, Spec],
    where: str,
    lineno: int,
    path: Path,
    check_envs: bool,
    slugs: dict[str, tuple[str, Any, int]],
    problems: list[str],
) -> Experiment | None:
    """The row's Experiment, or None with its problem added (env, config, file names)."""
    if check_envs:
        env_problem = _env_problem(record["env"], record.get("env_kwargs", {}), record.get("wrappers", ()))
        if env_problem:
            problems.append(f"{where}, column {env_problem[0]}: {env_problem[1]}")
            return None
    try:
        config = TrainConfig.from_dict({k: v for k, v in record.items() if k not in TABLE_ONLY}, where=where)
    except ConfigError as err:
        problems.append(_name_column(str(err), where, props))
        return None
    slug = env_slug(config.env, config.env_kwargs)
    first = slugs.setdefault(slug, (config.env, config.env_kwargs, lineno))
    if first[:2] != (config.env, config.env_kwargs):
        problems.append(
            f"{where}, column env_kwargs: names the same files ({slug}) as the different "
            f"environment on line {first[2]}; change one of them"
        )
        return None
    first_seed = int(record.get("first_seed", FIRST_SEED))
    role = str(record.get("role", "model"))
    return Experiment(record["experiment"], int(record["seeds"]), config, lineno, str(path), first_seed, role)


ALLOW_HINT = "list it under allow_import in the workflow config (allow_import: [{module}])"


def _parse_row(cells: dict[str, str], props: dict[str, Spec], where: str) -> tuple[dict[str, Any], list[str]]:
    """The typed record of a row (empty cells left out) and the problems of its cells."""
    record: dict[str, Any] = {}
    problems: list[str] = []
    for column, text in cells.items():
        s = props[column]
        if text == "":
            if column in REQUIRED:
                problems.append(f"{where}, column {column}: empty; expected {s.allowed()}")
            continue  # TrainConfig's default
        try:
            value = s.normalize(s.parse(text))
        except (ValueError, ConfigError) as err:
            problems.append(f"{where}, column {column}: {err}; expected {s.allowed()}")
            continue
        if s.problem(value) is not None:
            problems.append(f"{where}, column {column}: {text!r} is not allowed; expected {s.allowed()}")
            continue
        record[column] = value
    return record, problems


def _name_column(message: str, where: str, props: dict[str, Spec]) -> str:
    """Rewrite 'WHERE: key: problem' from TrainConfig as 'WHERE, column key: problem'."""
    rest = message[len(where) + 2 :] if message.startswith(where + ": ") else message
    key, _, problem = rest.partition(": ")
    if key in props:
        return f"{where}, column {key}: {problem}"
    return f"{where}: {rest}"


def _env_problem(env: str, env_kwargs: dict, wrappers: tuple) -> tuple[str, str] | None:
    """(column, problem) if the env cannot be made as the row asks, else None."""
    try:
        _check_env(env, json.dumps(env_kwargs, sort_keys=True), tuple(wrappers))
    except ConfigError as err:
        text = str(err)
        for column in ("env_kwargs", "wrappers", "env"):
            if text.startswith(column + ": "):
                return column, text[len(column) + 2 :]
        return "env", text
    return None


@cache
def _check_env(env: str, env_kwargs_json: str, wrappers: tuple[str, ...] = ()) -> dict[str, Any]:
    """The env's spec info; raises ConfigError for unknown ids or kwargs it does not accept."""
    from .policy import env_spec_info

    return env_spec_info(env, json.loads(env_kwargs_json), wrappers)


# ---- what the workflow needs ----------------------------------------------------------------
def runs(experiments: list[Experiment]) -> list[tuple[str, int]]:
    """(experiment, seed) of every run of the table, in table order."""
    return [run for e in experiments for run in e.runs()]


def stale_runs(experiments: list[Experiment], runs_dir: str | Path = "results/runs") -> list[str]:
    """The run folders of these rows whose run.json records another config than the row gives
    now, one line each naming the folder, every differing key (recorded and row values) and the
    row. Shipped runs are reported, never retrained, so a row edited after its runs were
    trained would otherwise be reported with settings its runs did not have. A run.json that
    fails its digests (`records.read_run_record`) is named with its problem."""
    from .records import read_run_record
    from .tree import TreeFormatError

    out = []
    for e in experiments:
        for name, seed in e.runs():
            path = Path(runs_dir) / name / f"seed{seed}" / "run.json"
            if not os.path.lexists(path):
                continue
            row = f"{e.source}, line {e.line} (experiment {e.name!r})"
            try:
                recorded = (read_run_record(path.parent) or {})["config"]
                config = e.run_config(seed)
                differ = config.differs_from(recorded)
            except TreeFormatError as err:
                out.append(f"{err}; {row}")
                continue
            except (ValueError, KeyError, TypeError, AttributeError):
                out.append(f"{path}: no config recorded (not a run.json of tree-es); {row}")
                continue
            if differ:
                want = config.to_dict()
                what = ", ".join(f"{k} {recorded.get(k)!r} (row: {want.get(k)!r})" for k in differ)
                out.append(f"{path}: trained with {what}; {row}")
    return out
