"""Retrain a finished run from its own record and say whether the files are the same.

`retrain(folder, out)` trains `folder/run.json`'s config (with the workers it recorded, which
cannot change the result) into `out`, then compares the files a run's results are: `tree.json`
and `eval.csv` byte for byte, `log.csv` row by row with the wall-clock columns left out. A run
retrains to the same files on any machine that runs the same BLAS kernels (tree_es._kernels).
"""

from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import Any

from .config import ConfigError, TrainConfig
from .records import WALL_COLUMNS


def _log_rows(text: str) -> list[dict[str, str]]:
    return [{k: v for k, v in row.items() if k not in WALL_COLUMNS} for row in csv.DictReader(io.StringIO(text))]


def differences(a: Path, b: Path) -> list[str]:
    """The result files of run folders a and b that differ (log.csv without wall-clock columns)."""
    out = []
    for name in ("tree.json", "eval.csv"):
        if (a / name).read_bytes() != (b / name).read_bytes():
            out.append(name)
    log_a, log_b = _log_rows((a / "log.csv").read_text()), _log_rows((b / "log.csv").read_text())
    if log_a != log_b:
        first = next((i for i, (x, y) in enumerate(zip(log_a, log_b)) if x != y), min(len(log_a), len(log_b)))
        out.append(f"log.csv (from generation {first + 1})")
    return out


def retrain(folder: Path, out: Path, progress: bool | float = False) -> tuple[dict[str, Any], list[str]]:
    """Train `folder`'s recorded config into `out`; the new record and the files that differ."""
    from .records import read_run_record
    from .search import train

    record = read_run_record(Path(folder), required=("tree.json", "eval.csv", "log.csv"))
    if record is None:
        raise ConfigError(f"{folder}: no run.json; retrain needs a finished run folder")
    config = TrainConfig.from_dict(record["config"], where=f"{folder}/run.json")
    new = train(config, Path(out), workers=int(record.get("workers") or 1), progress=progress)
    return new, differences(Path(folder), Path(out))
