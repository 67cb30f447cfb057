"""Live progress of one training run: a growing log.csv, progress lines, a bar, progress.json.

While `search.train` runs, the run folder's `log.csv` gets one row per generation
(appended and flushed, in exactly the format `records.write_csv` writes at the end), so it
can be followed with `tail -f` or read by other tools. `progress.json` beside it holds
the run's budget and its latest position (generation, env steps, incumbent, wall time,
host, pid); `tree-es status` (status.py) reads only these files, so it works for jobs
running on other machines, such as SLURM nodes sharing the file system. A run that
finishes removes `progress.json`: `run.json` then has the final numbers.

Progress is printed to stderr: a bar redrawn in place on a terminal, otherwise (a job's
log file) one plain line every `every` seconds, the first after generation 1.
"""

from __future__ import annotations

import csv
import math
import os
import platform
import sys
import time
from pathlib import Path
from types import TracebackType
from typing import IO, Any

from . import safeio
from .config import TrainConfig
from .records import LOG_COLUMNS, csv_cells, write_csv, write_json

PROGRESS_FILE = "progress.json"
#: seconds between progress lines when a caller asks for progress without a period
DEFAULT_EVERY = 10.0
#: seconds between rewrites of progress.json (and syncs of log.csv to disk)
STATE_EVERY = 5.0
BAR_WIDTH = 24


def progress_period(progress: bool | float) -> float:
    """Seconds between progress lines: True means `DEFAULT_EVERY`, False or 0 none."""
    if progress is True:
        return DEFAULT_EVERY
    return max(0.0, float(progress or 0))


def budget_fraction(config: dict[str, Any], generation: int, env_steps: int) -> float | None:
    """How much of the run's budget is spent (0..1): the nearer of its step and generation limits."""
    parts = []
    if config.get("max_env_steps"):
        parts.append(env_steps / config["max_env_steps"])
    if config.get("max_generations"):
        parts.append(generation / config["max_generations"])
    return min(1.0, max(parts)) if parts else None


def seconds_left(fraction: float | None, wall_s: float) -> float | None:
    """Estimated seconds to the end of the budget at the run's average speed so far."""
    if fraction is None or fraction <= 0 or not math.isfinite(wall_s):
        return None
    return max(0.0, wall_s * (1 - fraction) / fraction)


def format_duration(seconds: float | None) -> str:
    """H:MM:SS, or '-' when unknown."""
    if seconds is None or not math.isfinite(seconds):
        return "-"
    s = int(round(seconds))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


def _number(x: Any, fmt: str = ".2f") -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, fmt)


class RunProgress:
    """Keeps a run folder's `log.csv` and `progress.json` current and prints progress.

    `rows` are the generations already done (a resumed checkpoint's log): `log.csv` is
    rewritten to exactly them first, so a resumed run's file ends identical to an
    uninterrupted run's. `every` is the period of progress lines in seconds (0: none);
    `tty` (default: whether `stream` is a terminal) draws a bar instead.
    """

    def __init__(
        self,
        out_dir: Path,
        config: TrainConfig,
        rows: list[dict[str, Any]],
        *,
        every: float = 0.0,
        stream: IO[str] | None = None,
        tty: bool | None = None,
    ) -> None:
        self.out_dir = Path(out_dir)
        self.config = config.to_dict()
        self.every = float(every)
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(self.every > 0 and (self.stream.isatty() if tty is None else tty))
        self.started = time.time()
        self.resumed_from = rows[-1]["generation"] if rows else None
        self.last: dict[str, Any] | None = rows[-1] if rows else None
        self._next_line = 0.0  # monotonic time of the next plain line (0: at the first generation)
        self._next_state = 0.0
        safeio.ensure_folder(self.out_dir)
        self.log_path = self.out_dir / "log.csv"
        write_csv(self.log_path, LOG_COLUMNS, rows)
        self._log = safeio.open_append(self.log_path)
        self._writer = csv.writer(self._log)
        self._write_state("running")

    # -- per generation -----------------------------------------------------------------------
    def update(self, row: dict[str, Any]) -> None:
        """Append one generation's row to log.csv; print and refresh progress.json when due."""
        self._writer.writerow(csv_cells(LOG_COLUMNS, row))
        self._log.flush()
        self.last = row
        now = time.monotonic()
        if now >= self._next_state:
            os.fsync(self._log.fileno())  # visible to readers on other hosts (network file systems)
            self._write_state("running")
            self._next_state = now + STATE_EVERY
        if self.tty:
            self.stream.write("\r" + self.bar(row))
            self.stream.flush()
        elif self.every > 0 and now >= self._next_line:
            self.stream.write(self.line(row) + "\n")
            self.stream.flush()
            self._next_line = now + self.every

    def _fraction(self, row: dict[str, Any]) -> float | None:
        return budget_fraction(self.config, int(row["generation"]), int(row["env_steps"]))

    def _speed_eta(self, row: dict[str, Any]) -> tuple[str, str]:
        wall = float(row["wall_s"])
        speed = row["env_steps"] / wall if wall > 0 else math.nan
        return _number(speed, ",.0f"), format_duration(seconds_left(self._fraction(row), wall))

    def _steps(self, row: dict[str, Any]) -> str:
        budget = self.config.get("max_env_steps")
        return f"{row['env_steps']:,}" + (f"/{budget:,}" if budget else "")

    def line(self, row: dict[str, Any]) -> str:
        """The plain progress line of a generation (for log files)."""
        frac = self._fraction(row)
        speed, eta = self._speed_eta(row)
        pct = "" if frac is None else f" ({100 * frac:.1f}%)"
        stamp = time.strftime("%Y-%m-%d %H:%M:%S")
        return (
            f"[{stamp}] gen {row['generation']}  steps {self._steps(row)}{pct}  "
            f"best {_number(row['best'])}  incumbent {_number(row['incumbent_val'])}  "
            f"nodes {row['n_nodes']}  {speed} steps/s  eta {eta}"
        )

    def bar(self, row: dict[str, Any]) -> str:
        """The terminal's progress bar of a generation (redrawn in place)."""
        frac = self._fraction(row)
        speed, eta = self._speed_eta(row)
        filled = 0 if frac is None else int(round(BAR_WIDTH * frac))
        pct = "   ?" if frac is None else f"{100 * frac:3.0f}%"
        return (
            f"[{'#' * filled}{'.' * (BAR_WIDTH - filled)}] {pct} gen {row['generation']} "
            f"incumbent {_number(row['incumbent_val'])} nodes {row['n_nodes']} {speed} steps/s eta {eta} "
        )

    # -- state file ---------------------------------------------------------------------------
    def _write_state(self, status: str) -> None:
        row = self.last or {}
        write_json(
            self.out_dir / PROGRESS_FILE,
            {
                "status": status,
                "config": {
                    k: self.config.get(k)
                    for k in ("env", "model", "leaf", "seed", "max_env_steps", "max_generations", "label")
                },
                "host": platform.node(),
                "pid": os.getpid(),
                "started": round(self.started, 3),
                "updated": round(time.time(), 3),
                "resumed_from_generation": self.resumed_from,
                "every": self.every,
                **{
                    k: row.get(k)
                    for k in ("generation", "env_steps", "wall_s", "best_so_far", "incumbent_val", "n_nodes")
                },
            },
        )

    def done(self) -> None:
        """The run folder is complete (run.json written): remove progress.json."""
        (self.out_dir / PROGRESS_FILE).unlink(missing_ok=True)

    def __enter__(self) -> RunProgress:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        """Close log.csv; a run stopped by an exception is marked 'interrupted' or 'failed'."""
        self._log.close()
        if self.tty and self.last is not None:
            self.stream.write("\n")
        if exc_type is not None:
            if self.every > 0 and not self.tty and self.last is not None:
                self.stream.write(self.line(self.last) + "\n")
            interrupted = exc_type.__name__ == "Interrupted" or issubclass(exc_type, KeyboardInterrupt)
            self._write_state("interrupted" if interrupted else "failed")
        self.stream.flush()
