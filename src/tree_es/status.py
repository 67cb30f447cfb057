"""`tree-es status`: where every run under a folder stands, read from its files alone.

A run folder is finished when it has `run.json` and no newer `progress.json`; otherwise its
`progress.json` (kept current by progress.py while the run trains) gives its budget and
position. Nothing asks a scheduler, so the same command works for local jobs and for
SLURM jobs writing to a shared file system. A run whose process is gone (same host) or
that has not reported for much longer than its generations take is shown as `stalled`;
`interrupted` and `failed` runs recorded so themselves (rerun the same command to resume).
A folder whose files cannot be trusted (run.json failing its digests,
`records.read_run_record`; a progress.json that is not what progress.py writes) is shown as
`unreadable` with its problem, never with its numbers.
"""

from __future__ import annotations

import math
import os
import platform
import time
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .progress import PROGRESS_FILE, STATE_EVERY, budget_fraction, format_duration, seconds_left
from .records import LISTED_FILES, read_run_record
from .safeio import PROGRESS_BYTES, ReadError, load_json, printable
from .tree import TreeFormatError

#: a running run is `stalled` after this many seconds without news, or 5 generations' time if longer
STALE_AFTER = 120.0


@dataclass
class RunStatus:
    """One run's state and position."""

    run: str
    state: str  # running, done, interrupted, failed, stalled
    generation: int | None = None
    env_steps: int | None = None
    max_env_steps: int | None = None
    fraction: float | None = None  # share of the budget spent
    incumbent: float | None = None  # validation score of the incumbent
    test_mean: float | None = None
    speed: float | None = None  # training env steps per second
    wall_s: float | None = None
    eta_s: float | None = None
    host: str | None = None
    problem: str | None = None  # why an unreadable folder is not shown


def _read_progress(path: Path) -> dict[str, Any]:
    """progress.json as progress.py writes it: a JSON object whose `config` is an object;
    ReadError otherwise."""
    data = load_json(path, PROGRESS_BYTES, "progress.json", follow=False)
    if not isinstance(data, dict) or not isinstance(data.get("config", {}), dict):
        raise ReadError(f"{path}: not a progress file of tree-es (a JSON object with a config object)")
    return data


def _int(x: Any) -> int | None:
    return x if isinstance(x, int) and not isinstance(x, bool) else None


def _real(x: Any) -> float | None:
    ok = isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
    return float(x) if ok else None


def _text(x: Any) -> str | None:
    return x if isinstance(x, str) else None


def _alive(pid: Any) -> bool:
    try:
        os.kill(int(pid), 0)
    except (OSError, TypeError, ValueError):
        return False
    return True


def _speed(steps: Any, wall: Any) -> float | None:
    return steps / wall if isinstance(steps, int) and isinstance(wall, (int, float)) and wall > 0 else None


def run_status(folder: Path, name: str, now: float | None = None) -> RunStatus | None:
    """The status of the run folder `folder` (shown as `name`), or None if it is not one."""
    now = time.time() if now is None else now
    run_path, progress_path = folder / "run.json", folder / PROGRESS_FILE
    has_run, has_progress = os.path.lexists(run_path), os.path.lexists(progress_path)
    if has_run and (not has_progress or os.lstat(run_path).st_mtime >= os.lstat(progress_path).st_mtime):
        try:
            rec = read_run_record(folder, LISTED_FILES) or {}
        except TreeFormatError as err:
            return RunStatus(name, "unreadable", problem=str(err))
        cfg: dict[str, Any] = rec["config"] if isinstance(rec.get("config"), dict) else {}
        generations, steps = _int(rec.get("generations")), _int(rec.get("env_steps"))
        return RunStatus(
            name,
            "done",
            generations,
            steps,
            _int(cfg.get("max_env_steps")) or None,
            _fraction(cfg, generations or 0, steps or 0),
            _real(rec.get("incumbent_val")),
            _real(rec.get("test_mean")),
            _speed(steps, _real(rec.get("wall_s"))),
            _real(rec.get("wall_s")),
            0.0,
            _text(rec["machine"].get("host")) if isinstance(rec.get("machine"), dict) else None,
        )
    if not has_progress:
        return None
    try:
        p = _read_progress(progress_path)
    except ReadError as err:
        return RunStatus(name, "unreadable", problem=str(err))
    cfg = p.get("config") or {}
    generation, steps, wall = _int(p.get("generation")), _int(p.get("env_steps")), _real(p.get("wall_s"))
    fraction = None if generation is None else _fraction(cfg, generation, steps or 0)
    state = _text(p.get("status")) or "running"
    if state not in STATES:
        return RunStatus(name, "unreadable", problem=f"{progress_path}: unknown status {printable(state)!r}")
    if state == "running":
        per_generation = wall / generation if generation and wall is not None else 0.0
        silent = now - (_real(p.get("updated")) or 0.0) > max(STALE_AFTER, 5 * per_generation, 3 * STATE_EVERY)
        gone = p.get("host") == platform.node() and not _alive(p.get("pid"))
        if silent or gone:
            state = "stalled"
    eta = seconds_left(fraction, wall) if state == "running" and wall is not None else None
    return RunStatus(
        name,
        state,
        generation,
        steps,
        _int(cfg.get("max_env_steps")) or None,
        fraction,
        _real(p.get("incumbent_val")),
        None,
        _speed(steps, wall),
        wall,
        eta,
        _text(p.get("host")),
    )


#: the states a progress.json may record (progress.py)
STATES = ("running", "interrupted", "failed", "done")


def _fraction(cfg: dict[str, Any], generation: int, steps: int) -> float | None:
    """`budget_fraction` of a recorded config, None when its budget entries are not numbers."""
    limits = {k: cfg.get(k) for k in ("max_env_steps", "max_generations")}
    if any(v is not None and (_int(v) is None or v < 0) for v in limits.values()):
        return None
    return budget_fraction(limits, generation, steps)


def collect(roots: Iterable[Path]) -> list[RunStatus]:
    """The status of every run folder under `roots` (folders with run.json or progress.json)."""
    out = []
    now = time.time()
    for root in roots:
        root = Path(root)
        for here, dirs, files in os.walk(root):
            if {"run.json", PROGRESS_FILE} & {*files, *dirs}:  # a folder in their place is refused too
                folder = Path(here)
                name = folder.relative_to(root).as_posix() if folder != root else folder.name
                status = run_status(folder, name, now)
                if status is not None:
                    out.append(status)
                dirs.clear()  # a run folder holds no runs
            else:
                dirs.sort()
    return sorted(out, key=lambda s: s.run)


def _num(x: float | None, fmt: str) -> str:
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, fmt)


COLUMNS = ("run", "state", "steps", "done", "incumbent", "test", "steps/s", "elapsed", "left", "host")


def format_status(rows: list[RunStatus]) -> str:
    """A plain-text table of the runs and a closing count per state."""
    table = []
    for r in rows:
        steps = "-" if r.env_steps is None else f"{r.env_steps:,}"
        if r.max_env_steps:
            steps += f"/{r.max_env_steps:,}"
        table.append(
            (
                r.run,
                r.state,
                steps,
                "-" if r.fraction is None else f"{100 * r.fraction:.1f}%",
                _num(r.incumbent, ".2f"),
                _num(r.test_mean, ".2f"),
                _num(r.speed, ",.0f"),
                format_duration(r.wall_s),
                format_duration(r.eta_s) if r.state == "running" else "-",
                r.host or "-",
            )
        )
    widths = [max([len(c)] + [len(t[i]) for t in table]) for i, c in enumerate(COLUMNS)]
    left = {0, 1, 9}  # text columns; numbers align right

    def line(cells: Iterable[str]) -> str:
        return "  ".join(
            c.ljust(w) if i in left else c.rjust(w) for i, (c, w) in enumerate(zip(cells, widths))
        ).rstrip()

    counts = Counter(r.state for r in rows)
    total = f"{len(rows)} run{'s' if len(rows) != 1 else ''}: " + ", ".join(
        f"{n} {s}" for s, n in sorted(counts.items())
    )
    return "\n".join([line(COLUMNS), *(line(t) for t in table), total if rows else "no runs found"])
