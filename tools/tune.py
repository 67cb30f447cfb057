"""Train every run of a tuning table outside the pipeline, a few jobs at a time, into
`<out>/<experiment>/seed<N>` (checkpoints beside them, never committed), and with --commit add
each finished run folder to git as it lands, so that a stopped session loses no finished run.

    nice python tools/tune.py config/tuning/walker_screen.tsv results/tuning --jobs 2 --commit

A run folder that exists is skipped; an interrupted run resumes from its checkpoint.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from tree_es.experiments import load_experiments
from tree_es.records import json_text

TOOLS = Path(__file__).resolve().parent


def _train(cfg_file: Path, out: Path, log: Path) -> int:
    cmd = [
        sys.executable,
        "-m",
        "tree_es.cli",
        "train",
        "--config",
        str(cfg_file),
        "--out",
        str(out),
        "--progress",
        "60",
    ]
    with log.open("a") as f:
        return subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT).returncode


def _sign(folder: Path) -> None:
    """Add run.json's digest where the training code predates it (a frozen worktree's older
    tree-es), with this checkout's tools/run_digests.py and package, so readers accept the run."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    subprocess.run([sys.executable, str(TOOLS / "run_digests.py"), str(folder.resolve())], env=env, cwd=TOOLS.parent)


def _commit(folder: Path, message: str) -> None:
    """Commit the folder alone to the repository it is in (retried: another git command may hold the index)."""
    for _ in range(10):
        added = subprocess.run(["git", "add", "-f", "."], cwd=folder)
        done = subprocess.run(["git", "commit", "-q", "-m", message, "--", "."], cwd=folder)
        if added.returncode == 0 and done.returncode == 0:
            return
        time.sleep(5)
    print(f"could not commit {folder}", flush=True)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("table")
    p.add_argument("out", type=Path)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--commit", action="store_true", help="git add and commit each finished run folder")
    p.add_argument("--what", default="Tuning run", help="the commit message's first words (default: Tuning run)")
    p.add_argument("--only", nargs="*", default=None, help="experiment names to run (default: all)")
    p.add_argument(
        "--by-seed",
        action="store_true",
        help="run seed by seed (every row's first seed, then every row's second, ...), so that a "
        "stopped session leaves whole seeds rather than whole rows",
    )
    args = p.parse_args(argv)
    runs = []
    for e in load_experiments(args.table):
        if args.only and e.name not in args.only:
            continue
        for name, seed in e.runs():
            folder = args.out / name / f"seed{seed}"
            if not (folder / "run.json").exists():
                runs.append((e.run_config(seed), folder))
    if args.by_seed:  # a stable sort: rows keep their table order within a seed
        runs.sort(key=lambda item: item[0].seed)
    work = args.out / ".work"
    work.mkdir(parents=True, exist_ok=True)

    def one(item: tuple) -> None:
        config, folder = item
        tag = f"{folder.parent.name}_{folder.name}"
        cfg_file = work / f"{tag}.json"
        cfg_file.write_text(json_text(config.to_dict()))
        folder.parent.mkdir(parents=True, exist_ok=True)
        t0 = time.time()
        code = _train(cfg_file, folder, work / f"{tag}.log")
        print(f"{tag}: exit {code} after {time.time() - t0:.0f} s", flush=True)
        if code == 0:
            _sign(folder)
        if code == 0 and args.commit:
            _commit(folder, f"{args.what} {folder.parent.name}/{folder.name} ({args.table})")

    with ThreadPoolExecutor(args.jobs) as pool:
        list(pool.map(one, runs))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
