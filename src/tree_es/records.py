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
import hashlib
import io
import json
import math
import os
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from . import safeio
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
