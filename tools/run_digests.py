"""Add the digest of run.json's own fields to run folders written before run.json had one.

    python tools/run_digests.py                     # every results/runs/*/*/ folder
    python tools/run_digests.py runs/a runs/b       # these run folders

Readers refuse a run.json without `digest` (tree_es.records.read_run_record). This appends
the field, as `records.write_run_folder` writes it now, and changes nothing else: the other
keys keep their order and text (the file is rewritten by the same writer and checked to
differ only by the added line), and log.csv, tree.json and eval.csv are not touched. A folder
whose files do not match the digests run.json lists is refused: its record is not signed.
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

from tree_es.records import json_text, record_digest


def add_digest(folder: Path) -> str:
    """Add `digest` to `folder`/run.json; returns what was done, or raises ValueError."""
    path = folder / "run.json"
    text = path.read_text(encoding="utf-8")
    record = json.loads(text)
    if not isinstance(record, dict) or json_text(record) != text:
        raise ValueError(f"{path}: not as tree-es writes run.json; left as it is")
    if "digest" in record:
        return f"{path}: has a digest already"
    for name, expected in (record.get("files") or {}).items():
        if "/" in name or hashlib.sha256((folder / name).read_bytes()).hexdigest() != expected:
            raise ValueError(f"{folder / name}: does not match {path}; left as it is")
    value = record_digest(record)
    new = json_text({**record, "digest": value})
    if not text.endswith("\n}\n") or new != text[:-3] + f',\n "digest": "{value}"\n}}\n':
        raise ValueError(f"{path}: would change more than its digest; left as it is")
    path.write_text(new, encoding="utf-8")
    return f"{path}: digest added"


def main(argv: list[str]) -> int:
    """Add digests to the run folders given (default: results/runs/*/*)."""
    folders = [Path(a) for a in argv] or sorted(p.parent for p in Path("results/runs").glob("*/*/run.json"))
    failed = 0
    for folder in folders:
        try:
            print(add_digest(folder))
        except (OSError, ValueError) as err:
            print(f"error: {err}", file=sys.stderr)
            failed += 1
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
