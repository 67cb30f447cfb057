"""Run records: one writer for the run folder, and readers for what it holds.

Files of a run folder (see docs/architecture.md): `log.csv` (one row per generation),
`tree.json` (the incumbent model), `eval.csv` (test episodes) and `run.json` (config,
seeds, versions, results, the SHA-256 of the other three, and the SHA-256 of its own fields,
`digest`). The four are published together by `write_run_folder` (a temporary folder, then
renames), so a folder never pairs files of two runs; single files are written atomically.
`read_run_record` is the one check of a folder's digests, used by every reader of run
folders (evaluate, show, status, compare, the pipeline's aggregate); all reads go through
`tree_es.safeio` (bounded, regular files only).
"""

from __future__ import annotations

import csv
import functools
import hashlib
import io
import json
import math
import os
import platform
import shutil
import subprocess
from collections.abc import Callable, Iterable
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from . import safeio
from .models import FORMAT, VERSION, model_from_dict
from .policy import Adapter, make_env
from .tree import TreeFormatError

LOG_COLUMNS = [
    "generation",
    "evaluations",
    "env_steps",
    "wall_s",
    "best",
    "mean",
    "std",
    "best_so_far",
    "val_score",
    "incumbent_val",
    "sigma",
    "popsize",
    "n_nodes",
    "depth",
    "n_weights",
    "grew",
    "restarted",
    "nonfinite",
    "cma_stop",
]
#: columns that measure wall-clock time and so differ between otherwise identical runs
WALL_COLUMNS = ("wall_s", "wall_to_solve")


#: packages whose versions run.json records: those that determine a run's results
VERSIONED = ("tree-es", "numpy", "gymnasium", "cma", "box2d", "envpool", "scipy", "pandas")


def versions() -> dict[str, str]:
    """Versions of Python and of the packages that determine a run's results."""
    out = {"python": platform.python_version()}
    for name in VERSIONED:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            if name != "envpool":
                out[name] = "not installed"
    return out


def _cpu_model() -> str:
    """The CPU's model name (/proc/cpuinfo on Linux), else what `platform` knows."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return " ".join(line.split(":", 1)[1].split())
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine() -> dict[str, Any]:
    """The host a run trains on: name, CPU model, core count (usable and total), memory, OS."""
    try:
        usable = len(os.sched_getaffinity(0))  # what SLURM or taskset gave this process
    except (AttributeError, OSError):
        usable = os.cpu_count() or 0
    try:
        pages, size = os.sysconf("SC_PHYS_PAGES"), os.sysconf("SC_PAGE_SIZE")
        memory_gib: float | None = round(pages * size / 2**30, 1)
    except (AttributeError, ValueError, OSError):
        memory_gib = None
    return {
        "host": platform.node(),
        "cpu": _cpu_model(),
        "cores": os.cpu_count() or 0,
        "cores_usable": usable,
        "memory_gib": memory_gib,
        "os": f"{platform.system()} {platform.release()}",
    }


def setup_summary(records: Iterable[dict[str, Any]]) -> dict[str, Any]:
    """The machines and package versions a set of runs (their run.json records) used.

    `machines`: one entry per distinct (cpu, cores) with its hosts and number of runs,
    most runs first; `versions`: every package with the sorted distinct versions seen;
    `runs`: how many records there were, `unknown_machine`: how many lack `machine`.
    """
    groups: dict[tuple[str, int], dict[str, Any]] = {}
    seen: dict[str, set[str]] = {}
    n = unknown = 0
    for rec in records:
        n += 1
        for name, version in (rec.get("versions") or {}).items():
            seen.setdefault(name, set()).add(str(version))
        m = rec.get("machine")
        if not m:
            unknown += 1
            continue
        key = (str(m.get("cpu", "")), int(m.get("cores") or 0))
        g = groups.setdefault(
            key,
            {
                "cpu": key[0],
                "cores": key[1],
                "memory_gib": m.get("memory_gib"),
                "os": m.get("os"),
                "hosts": set(),
                "runs": 0,
            },
        )
        g["hosts"].add(str(m.get("host", "")))
        g["runs"] += 1
    machines = sorted(groups.values(), key=lambda g: (-g["runs"], g["cpu"], g["cores"]))
    for g in machines:
        g["hosts"] = sorted(g["hosts"])
    return {
        "runs": n,
        "unknown_machine": unknown,
        "machines": machines,
        "versions": {name: sorted(v) for name, v in sorted(seen.items())},
    }


def source_fingerprint(root: Path) -> str:
    """SHA-256 (16 hex digits) of the .py and .c files (the step kernel's source) under `root`,
    `study/` left out, by path and content."""
    digest = hashlib.sha256()
    for path in sorted([*root.rglob("*.py"), *root.rglob("*.c")]):
        rel = path.relative_to(root)
        if "study" in rel.parts or "__pycache__" in rel.parts:
            continue
        digest.update(rel.as_posix().encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()[:16]


@functools.lru_cache(maxsize=1)
def package_fingerprint() -> str:
    """The `source_fingerprint` of the installed tree_es package's learning side.

    Any edit to a module a run executes changes it, so a checkpoint written by other code
    is refused instead of resumed into a mixed run. `study/` (figures, tables, paper) is
    left out: the learning side never imports it.
    """
    return source_fingerprint(Path(__file__).resolve().parent)


def git_commit(path: Path | None = None) -> str | None:
    """The commit of the source checkout, if it is a git repository."""
    here = Path(path or Path(__file__).resolve().parent)
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=5, check=True
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None


def json_text(data: Any) -> str:
    """The text `write_json` writes: indented JSON, NaN and inf as null."""
    return json.dumps(_clean(data), indent=1, sort_keys=False) + "\n"


def write_json(path: Path, data: Any) -> None:
    """Write JSON atomically (temp file + rename), NaN written as null."""
    _write_atomic(Path(path), json_text(data))


def _write_atomic(path: Path, text: str) -> None:
    """Write `text` to a temporary file and rename it (safeio.write_atomic: regular files only)."""
    safeio.write_atomic(Path(path), text)


def _clean(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return None if not math.isfinite(float(x)) else float(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def _fmt(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, (float, np.floating)):
        return "" if math.isnan(v) else repr(float(v))
    return str(v)


def csv_cells(columns: list[str], row: dict[str, Any]) -> list[str]:
    """One row of a CSV file as `write_csv` writes it (the live log.csv appends the same)."""
    return [_fmt(row.get(c)) for c in columns]


def csv_text(columns: list[str], rows: list[dict[str, Any]]) -> str:
    """The text `write_csv` writes."""
    out = io.StringIO(newline="")
    w = csv.writer(out)
    w.writerow(columns)
    for row in rows:
        w.writerow(csv_cells(columns, row))
    return out.getvalue()


def write_csv(path: Path, columns: list[str], rows: list[dict[str, Any]]) -> None:
    """Write rows (dicts) as CSV with a fixed column order; floats as repr (exact)."""
    _write_atomic(Path(path), csv_text(columns, rows))


# ---- the final files of a run folder, written together -------------------------------------
def digest(text: str | bytes) -> str:
    """SHA-256 of a file's content, as run.json records it."""
    return hashlib.sha256(text.encode() if isinstance(text, str) else text).hexdigest()


def record_digest(record: dict[str, Any]) -> str:
    """SHA-256 of a run.json record's fields (`digest` left out), over their canonical JSON."""
    fields = _clean({k: v for k, v in record.items() if k != "digest"})
    return digest(json.dumps(fields, sort_keys=True, separators=(",", ":"), ensure_ascii=True))


def write_run_folder(
    out_dir: Path,
    files: dict[str, str],
    record: dict[str, Any],
    before_publish: Callable[[], None] | None = None,
) -> dict[str, Any]:
    """Publish a run's final files so that the folder never pairs files of two runs.

    `record` (run.json) gets a ``files`` entry with the SHA-256 of each of `files` and a
    ``digest`` of its own fields (`record_digest`); all are written into a temporary folder
    beside `out_dir`, which then replaces it: swapped with the old folder in one step
    (safeio.exchange), or where that is not possible the old folder is renamed away and the
    new one renamed into place; the old one is then removed. A kill at any point leaves either
    the old folder or the new one (after two renames also none, which `remove_stale_parts`
    restores), never a mixture. `before_publish` is called before anything is written and
    again before the first rename; an exception it raises (a signal) leaves the old folder as
    it was. Every name is created anew, never written through a symlink (safeio). Returns the
    record as written.
    """
    out_dir = Path(out_dir)
    record = {**record, "files": {name: digest(text) for name, text in files.items()}}
    record["digest"] = record_digest(record)
    new, old = part_path(out_dir, "new"), part_path(out_dir, "old")
    if before_publish is not None:
        before_publish()
    for stale in (new, old):
        safeio.remove_folder(stale)
    try:
        safeio.make_folder(new)
        for name, text in {**files, "run.json": json_text(record)}.items():
            safeio.write_new(new / name, text, fsync=True)
        if before_publish is not None:
            before_publish()
        if safeio.is_folder(out_dir) and safeio.exchange(new, out_dir):
            shutil.rmtree(new, ignore_errors=True)  # the previous folder, swapped out in one step
            return record
        if safeio.lstat(out_dir) is not None:
            safeio.move_folder(out_dir, old)
        os.replace(new, out_dir)
    except BaseException:
        shutil.rmtree(new, ignore_errors=True)
        if safeio.is_folder(old) and safeio.lstat(out_dir) is None:
            os.replace(old, out_dir)  # put the previous folder back
        raise
    shutil.rmtree(old, ignore_errors=True)
    return record


#: what the folders beside a run folder are for: the next folder while it is written, the
#: previous one while they are swapped, and the live files of a retrain of a finished run
PARTS = ("new", "old", "live")


def part_path(out_dir: Path, part: str) -> Path:
    """The hidden folder ``.<name>.<part>-<pid>`` beside a run folder (`PARTS`)."""
    out_dir = Path(out_dir)
    return out_dir.with_name(f".{out_dir.name}.{part}-{os.getpid()}")


def remove_stale_parts(out_dir: Path) -> None:
    """Remove the folders a killed run left beside `out_dir` (and its temporary files inside).

    A previous folder (``.old-``) left with no run folder is the run folder (killed between
    the two renames) and is put back. Only real folders are touched: a symlink or other
    file at one of these names is refused (safeio.remove_folder), not followed."""
    out_dir = Path(out_dir)
    for part in ("new", "live", "old"):
        for stale in sorted(out_dir.parent.glob(f".{out_dir.name}.{part}-*")):
            if part == "old" and safeio.lstat(out_dir) is None:
                safeio.move_folder(stale, out_dir)  # killed between the two renames: the old folder is the run
            else:
                safeio.remove_folder(stale)
    if safeio.is_folder(out_dir):
        for leftover in out_dir.iterdir():
            if safeio.is_temp_name(leftover.name) and safeio.is_file(leftover):
                leftover.unlink()


#: the files a complete run folder's run.json lists (and so the files its digests cover)
LISTED_FILES = ("log.csv", "tree.json", "eval.csv")


def read_run_record(folder: Path, required: tuple[str, ...] = ()) -> dict[str, Any] | None:
    """A run folder's run.json, checked against its own digest and the files it lists; None if
    the folder has no run.json.

    Raises TreeFormatError, naming the file, when run.json is unreadable (`tree_es.safeio`), has
    no digest or one its fields do not match, lists a file that is not a plain name inside the
    folder (an absolute path, ``..``, a symbolic link) or whose content differs (a folder holding
    files of two runs, or an edited file), or does not list each of `required`."""
    from .safeio import MODEL_BYTES, RUN_FILE_BYTES, RUN_RECORD_BYTES, ReadError, load_json, read_bytes

    folder = Path(folder)
    path = folder / "run.json"
    if not os.path.lexists(path):
        return None
    rerun = "rerun training for this folder"
    try:
        record = load_json(path, RUN_RECORD_BYTES, "run.json", follow=False)
    except ReadError as err:
        raise TreeFormatError(f"{err}; {rerun}") from None
    if not isinstance(record, dict):
        raise TreeFormatError(f"{path}: not a run record (a JSON object); {rerun}")
    if "digest" not in record:
        raise TreeFormatError(
            f"{path}: has no digest of its fields (written by an older tree-es?); {rerun}, or add it with "
            "python tools/run_digests.py if you trust the folder"
        )
    if record["digest"] != record_digest(record):
        raise TreeFormatError(f"{path}: its fields do not match its digest (edited after the run?); {rerun}")
    files = record.get("files") or {}
    if not isinstance(files, dict):
        raise TreeFormatError(f"{path}: 'files' must map file names to SHA-256 digests; {rerun}")
    unlisted = [name for name in required if name not in files]
    if unlisted:
        raise TreeFormatError(f"{path}: lists no digest of {', '.join(unlisted)}; {rerun}")
    for name, expected in files.items():
        if not _plain_name(name) or not isinstance(expected, str):
            raise TreeFormatError(f"{path}: lists {name!r}, which is not a file of this folder; {rerun}")
        target = folder / name
        if not os.path.lexists(target):
            continue
        try:
            data = read_bytes(target, MODEL_BYTES if name == "tree.json" else RUN_FILE_BYTES, name, follow=False)
        except ReadError as err:
            raise TreeFormatError(f"{err}; {rerun}") from None
        if digest(data) != expected:
            raise TreeFormatError(
                f"{target}: does not match {path} (the folder holds files of two runs, or an edited file); "
                f"{rerun}, or evaluate a copy of the file outside it"
            )
    return record


def _plain_name(name: Any) -> bool:
    """A file name directly inside a folder: not empty, absolute, ``.``, ``..`` or a path."""
    return isinstance(name, str) and name not in ("", ".", "..", "run.json") and not any(c in name for c in "/\\\0")


def model_record(
    model: Any,
    env_id: str,
    env_kwargs: dict,
    adapter: Adapter,
    visits: list[int] | None = None,
    obs_scaling: str = "none",
    wrappers: tuple = (),
) -> dict[str, Any]:
    """The content of tree.json: the model with its env (and observation wrappers, if any),
    observation scaling and readable names."""
    return {
        "format": FORMAT,
        "version": VERSION,
        "env": env_id,
        "env_kwargs": env_kwargs,
        **({"wrappers": list(wrappers)} if wrappers else {}),
        "leaf": getattr(getattr(model, "tree", None), "leaf", None),
        "feature_names": adapter.feature_names,
        "action_names": adapter.action_names,
        "discrete": adapter.discrete,
        "obs_scaling": obs_scaling,
        "model": model.to_dict(),
        "visits": visits,
    }


def read_model_file(path: Path) -> dict[str, Any]:
    """Read and check a tree.json; raises TreeFormatError naming the file and the problem."""
    from .safeio import MODEL_BYTES, ReadError, load_json

    path = Path(path)
    if path.is_dir():
        raise TreeFormatError(f"{path}: is a folder; give the tree.json inside it")
    try:
        data = load_json(path, MODEL_BYTES, "tree.json")
    except ReadError as err:
        raise TreeFormatError(str(err)) from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise TreeFormatError(f"{path}: not a tree-es model file (expected format {FORMAT!r})")
    if data.get("version") != VERSION:
        raise TreeFormatError(
            f"{path}: model file version {data.get('version')!r} is not supported (this tree-es reads {VERSION})"
        )
    for key in ("env", "model"):
        if key not in data:
            raise TreeFormatError(f"{path}: missing key {key!r}")
    return data


def load_model(path: Path) -> tuple[Any, dict[str, Any]]:
    """The model stored in a tree.json and the file's metadata.

    Refused with a TreeFormatError naming the file: malformed structure, non-finite weights,
    bad visit counts, and a tree.json that does not match the run.json beside it."""
    path = Path(path)
    data = read_model_file(path)
    if path.name == "tree.json":
        read_run_record(path.parent)  # checks run.json's digests, this file's among them
    if not isinstance(data["env"], str) or not isinstance(data.get("env_kwargs") or {}, dict):
        raise TreeFormatError(f"{path}: 'env' must be an id and 'env_kwargs' an object")
    from .config import spec

    raw = data.get("wrappers") or []
    if not isinstance(raw, list) or spec("wrappers").problem(tuple(raw)):
        raise TreeFormatError(f"{path}: 'wrappers' must be a list of {spec('wrappers').allowed()}")
    try:
        model = model_from_dict(data["model"])
    except TreeFormatError as err:
        raise TreeFormatError(f"{path}: {err}") from None
    except Exception as err:  # noqa: BLE001 - any other malformed structure gets the same one line
        raise TreeFormatError(f"{path}: malformed model ({type(err).__name__}: {err})") from None
    if not np.all(np.isfinite(model.get_weights())):
        raise TreeFormatError(f"{path}: the model has non-finite weights (nan or inf)")
    _check_metadata(path, data, model_shape(model))
    visits = data.get("visits")
    if visits is not None and (
        not isinstance(visits, list)
        or len(visits) != getattr(model, "n_nodes", -1)
        or not all(isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in visits)
    ):
        raise TreeFormatError(f"{path}: 'visits' must be one count >= 0 per node ({getattr(model, 'n_nodes', '?')})")
    return model, data


def model_shape(model: Any) -> tuple[int, int]:
    """(inputs, outputs) of a tree or MLP model."""
    tree = getattr(model, "tree", None)
    if tree is not None:
        return int(tree.n_inputs), int(tree.n_outputs)
    sizes = model.layout().sizes
    return int(sizes[0]), int(sizes[-1])


def _check_metadata(path: Path, data: dict[str, Any], shape: tuple[int, int]) -> None:
    """The readable-name and scaling entries of a tree.json match the model they describe."""
    from .config import LEAVES, OBS_SCALINGS

    for key, n in (("feature_names", shape[0]), ("action_names", shape[1])):
        names = data.get(key)
        if names is not None and (
            not isinstance(names, list) or len(names) != n or not all(isinstance(x, str) for x in names)
        ):
            raise TreeFormatError(f"{path}: '{key}' must be {n} names, one per model {key.split('_')[0]}")
    if not isinstance(data.get("discrete", True), bool):
        raise TreeFormatError(f"{path}: 'discrete' must be true or false")
    if data.get("obs_scaling", "none") not in OBS_SCALINGS:
        raise TreeFormatError(f"{path}: 'obs_scaling' must be one of {', '.join(OBS_SCALINGS)}")
    if data.get("leaf") is not None and data.get("leaf") not in LEAVES:
        raise TreeFormatError(f"{path}: 'leaf' must be one of {', '.join(LEAVES)}")


class Agent:
    """A trained model acting in its env: raw observation in, env action out."""

    def __init__(self, model: Any, meta: dict[str, Any]) -> None:
        from .models import batched

        self.model = model
        self.meta = meta
        self.env_id: str = meta["env"]
        self.env_kwargs: dict = dict(meta.get("env_kwargs") or {})
        self.wrappers: tuple = tuple(meta.get("wrappers") or ())
        env = make_env(self.env_id, self.env_kwargs, wrappers=self.wrappers)
        leaf = getattr(getattr(model, "tree", None), "leaf", "linear")
        self.adapter = Adapter.for_env(env, self.env_id, leaf, meta.get("obs_scaling", "none"))
        env.close()
        self._policy = batched(model.layout(), model.get_weights()[None, :])

    def act(self, obs: np.ndarray) -> Any:
        """The action for one raw observation."""
        x = self.adapter.inputs(np.asarray(obs)[None, :])
        a = self.adapter.actions(self._policy.forward(x))[0]
        return int(a) if self.adapter.discrete else a.astype(np.float32)


def load_agent(path: Path) -> Agent:
    """An `Agent` for the model in a tree.json."""
    model, meta = load_model(path)
    return Agent(model, meta)
