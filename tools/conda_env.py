"""Write workflow/envs/tree-es.yaml, the conda environment of every rule, from requirements.lock.

    python tools/conda_env.py          # write it
    python tools/conda_env.py --check  # exit 1 if it differs from what the lock gives

`snakemake --software-deployment-method conda` (a cluster without the venv) builds the
environment from it: Python and pip from conda-forge, then every pin of the lock with its
SHA-256 hashes (pip's hash-checking mode, as the README's install), and the post-deploy
script beside it installs tree-es itself from the working folder without dependencies.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LOCK = ROOT / "requirements.lock"
ENV = ROOT / "workflow" / "envs" / "tree-es.yaml"
#: the Python of the environment: the oldest the lock has wheels for (its header names them)
PYTHON = "3.11"
HEADER = """\
# The conda environment of every rule (`conda:` in workflow/rules/*.smk) for
# `snakemake --software-deployment-method conda`: Python and pip from conda-forge, then every
# package of requirements.lock with its hashes; tree-es.post-deploy.sh installs tree-es.
# LaTeX (rule paper) stays a system dependency (docs/paper.md).
# Generated from requirements.lock by tools/conda_env.py; run it again after changing the lock.
"""


def pins(lock_text: str) -> list[str]:
    """The lock's requirements, one line each: ``name==version --hash=sha256:... ...``."""
    joined = re.sub(r"\\\n\s*", " ", lock_text)
    lines = [line.split("#", 1)[0].strip() for line in joined.splitlines()]
    return [" ".join(line.split()) for line in lines if line]


def env_text(lock_text: str) -> str:
    """The environment file's text for a lock file's text."""
    body = [
        "channels:",
        "  - conda-forge",
        "  - nodefaults",
        "dependencies:",
        f"  - python={PYTHON}",
        "  - pip",
        "  - pip:",
        *("      - '" + pin.replace("'", "''") + "'" for pin in pins(lock_text)),  # markers hold double quotes
    ]
    return HEADER + "\n".join(body) + "\n"


def main(argv: list[str]) -> int:
    """Write the environment file, or with --check compare it with the lock."""
    text = env_text(LOCK.read_text())
    if "--check" in argv:
        if not ENV.is_file() or ENV.read_text() != text:
            print(f"{ENV.relative_to(ROOT)} is stale: run python tools/conda_env.py", file=sys.stderr)
            return 1
        return 0
    ENV.write_text(text)
    print(f"wrote {ENV.relative_to(ROOT)} ({len(pins(LOCK.read_text()))} packages)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
