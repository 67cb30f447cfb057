"""Where and with what a run was made: package versions, the machine, the git commit and the
fingerprint of the learning side's source (checkpoints refuse other code), as run.json records
them; `setup_summary` condenses them over many runs for the chapter's setup section.
"""

from __future__ import annotations

import functools
import hashlib
import os
import platform
import subprocess
from collections.abc import Iterable
from importlib import metadata
from pathlib import Path
from typing import Any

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
