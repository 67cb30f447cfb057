"""Write requirements.lock: every package of tree-es and its extras, pinned, with hashes.

    python .ci/make_lock.py /path/to/python3.11 /path/to/python3.12 /path/to/python3.13

Each interpreter resolves `.[test,slurm,fast,lint]` with pip (`install --dry-run --report`,
nothing installed), constrained by the pins of the current requirements.lock, so versions
stay as they are unless a pin is edited or deleted (then pip picks the newest that fits).
The lock gets the SHA-256 of every file pip chose on any of the interpreters (the wheels
of this platform for each Python, or the sdist), so `pip install --require-hashes -r
requirements.lock` verifies the install on each of them. A package that resolves to
different versions on two interpreters stops the script: pin it. A package that another
one requires with extras (textual needs `markdown-it-py[linkify]`) is pinned with those
extras: pip's hash-checking mode otherwise takes the extras' requirement for an unpinned
one as soon as the index has a newer release than the pin.
"""

from __future__ import annotations

import json
import platform
import re
import subprocess
import sys
import tempfile
from pathlib import Path

from packaging.requirements import Requirement

ROOT = Path(__file__).resolve().parents[1]
LOCK = ROOT / "requirements.lock"
EXTRAS = "test,slurm,fast,lint,dev"
HEADER = """\
# Every Python package of tree-es and its extras ({extras}), pinned, with
# the SHA-256 of each file pip installs on {platform} for Python {pythons}.
# Install (README, .ci/run):
#     pip install --require-hashes -r requirements.lock && pip install --no-deps -e .
# Regenerate after changing pyproject.toml or a pin below (nothing is installed):
#     python .ci/make_lock.py PYTHON3.11 PYTHON3.12 PYTHON3.13
"""


def pins(path: Path) -> list[str]:
    """`name==version` of every entry of an existing lock (extras dropped: constraints take none)."""
    text = re.sub(r"\\\n\s*", " ", path.read_text()) if path.exists() else ""
    found = re.finditer(r"^([A-Za-z0-9._-]+)(?:\[[^\]]*\])?(==[^\s;#\\]+)", text, re.M)
    return [m[1] + m[2] for m in found]


def normalize(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


Resolved = dict[str, tuple[str, str, set[str], set[str]]]


def resolve(python: str, constraints: Path) -> tuple[str, Resolved]:
    """(Python version, {normalized name: (name, version, sha256 hashes, extras others ask for)})."""
    with tempfile.TemporaryDirectory() as tmp:
        report = Path(tmp) / "report.json"
        subprocess.run(
            [
                python,
                "-m",
                "pip",
                "install",
                "--quiet",
                "--dry-run",
                "--ignore-installed",
                "--report",
                str(report),
                "-c",
                str(constraints),
                f"{ROOT}[{EXTRAS}]",
            ],
            check=True,
        )
        data = json.loads(report.read_text())
    out: Resolved = {}
    wanted: dict[str, set[str]] = {}  # extras that an installed package requires unconditionally
    for item in data["install"]:
        meta = item["metadata"]
        for spec in meta.get("requires_dist", []):
            req = Requirement(spec)
            if req.extras and (req.marker is None or "extra" not in str(req.marker)):
                wanted.setdefault(normalize(req.name), set()).update(req.extras)
        hashes = item.get("download_info", {}).get("archive_info", {}).get("hashes", {})
        if "sha256" not in hashes:  # the project itself (a local folder)
            continue
        out[normalize(meta["name"])] = (meta["name"], meta["version"], {hashes["sha256"]}, set())
    for key, extras in wanted.items():
        if key in out:
            out[key][3].update(extras)
    version = subprocess.run(
        [python, "-c", "import platform; print(platform.python_version())"], capture_output=True, text=True, check=True
    ).stdout.strip()
    return version, out


def main(pythons: list[str]) -> int:
    with tempfile.TemporaryDirectory() as tmp:
        constraints = Path(tmp) / "pins.txt"
        constraints.write_text("\n".join(pins(LOCK)) + "\n")
        merged: Resolved = {}
        where: dict[str, list[str]] = {}  # the Pythons (major.minor) that need each package
        seen = []
        for python in pythons:
            version, found = resolve(python, constraints)
            seen.append(version)
            for key, (name, ver, hashes, extras) in found.items():
                if key in merged and merged[key][1] != ver:
                    sys.exit(
                        f"{name}: {merged[key][1]} on one Python, {ver} on Python {version}: pin it in {LOCK.name}"
                    )
                entry = merged.setdefault(key, (name, ver, set(), set()))
                entry[2].update(hashes)
                entry[3].update(extras)
                where.setdefault(key, []).append(".".join(version.split(".")[:2]))
    lines = [
        HEADER.format(
            extras=EXTRAS.replace(",", ", "),
            platform=f"{platform.system()} {platform.machine()}",
            pythons=", ".join(seen),
        )
    ]
    everywhere = sorted({".".join(v.split(".")[:2]) for v in seen})
    for key in sorted(merged):
        name, ver, hashes, extras = merged[key]
        pin = f"{name}[{','.join(sorted(extras))}]=={ver}" if extras else f"{name}=={ver}"
        if sorted(where[key]) != everywhere:  # e.g. a backport only older Pythons need
            pin += " ; " + " or ".join(f'python_version == "{v}"' for v in sorted(where[key]))
        lines.append(" \\\n".join([pin, *(f"    --hash=sha256:{h}" for h in sorted(hashes))]) + "\n")
    LOCK.write_text("".join(lines))
    print(f"{LOCK}: {len(merged)} packages for Python {', '.join(seen)}")
    return 0


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    sys.exit(main(sys.argv[1:]))
