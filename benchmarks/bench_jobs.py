"""How should a study's training jobs share the cores? (issue 11.4, the walker study's 2 hours).

    python benchmarks/bench_jobs.py             # about 8 minutes on 2 idle cores
    python benchmarks/bench_jobs.py --quick     # a minute; checks that it works, not timing

Trains the same `--jobs` runs (seeds 1000, 1001, ...: tuning seeds) of a walker study recipe
(`config/growth_walker.tsv`'s walker_growth_validation: linear leaves, envpool, running
normalization, popsize 24, one episode per evaluation, growth on validation stagnation with
warm restarts) twice, as Snakemake would with `--cores 2`:

A. one job at a time with 2 workers (`threads: 2` in the config), then
B. two jobs at a time with 1 worker each (`threads: 1`).

Prints both wall times and their ratio, and checks that both ways give the same run files
except the wall-clock column (an episode depends only on its weights and seed, so results
do not depend on the number of workers). A single job leaves part of the second core idle:
envpool waits for the longest episode of each lockstep batch, and the 100 test episodes run
on gymnasium; two jobs at once fill those gaps.
"""

from __future__ import annotations

import argparse
import csv
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from tree_es.records import WALL_COLUMNS

RECIPE = [
    "--env", "BipedalWalker-v3", "--model", "tree", "--leaf", "linear", "--popsize", "24",
    "--episodes", "1", "--obs-scaling", "running", "--backend", "envpool", "--growth-restart", "warm",
]  # fmt: skip


def train(out: Path, seed: int, workers: int, steps: int, test_episodes: int) -> subprocess.Popen:
    """Start one `tree-es train` run of the recipe; returns the process."""
    cmd = [sys.executable, "-m", "tree_es.cli", "train", *RECIPE, "--seed", str(seed), "--workers", str(workers)]
    cmd += ["--max-env-steps", str(steps), "--test-episodes", str(test_episodes), "--out", str(out), "--quiet"]
    return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def finish(procs: list[subprocess.Popen]) -> None:
    """Wait for every process; a failed run stops the benchmark with its error."""
    for p in procs:
        _, err = p.communicate()
        if p.returncode:
            sys.exit(f"tree-es train failed ({p.returncode}):\n{err}")


def same_results(a: Path, b: Path) -> bool:
    """True when two run folders hold the same log (wall-clock column aside), tree and test episodes."""
    with (a / "log.csv").open() as fa, (b / "log.csv").open() as fb:
        rows_a, rows_b = list(csv.DictReader(fa)), list(csv.DictReader(fb))
    strip = [[{k: v for k, v in r.items() if k not in WALL_COLUMNS} for r in rows] for rows in (rows_a, rows_b)]
    files = all((a / f).read_bytes() == (b / f).read_bytes() for f in ("tree.json", "eval.csv"))
    return strip[0] == strip[1] and files


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--jobs", type=int, default=2, help="runs per way (default 2)")
    parser.add_argument("--steps", type=int, default=1_000_000, help="training env steps per run (default 1e6)")
    parser.add_argument("--test-episodes", type=int, default=100, help="gymnasium test episodes per run (default 100)")
    parser.add_argument("--quick", action="store_true", help="2 runs of 50,000 steps and 5 test episodes")
    args = parser.parse_args(argv)
    if args.quick:
        args.jobs, args.steps, args.test_episodes = 2, 50_000, 5
    seeds = [1000 + i for i in range(args.jobs)]
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; {args.jobs} runs of {args.steps:,} steps")
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        t0 = time.perf_counter()
        for s in seeds:
            finish([train(root / "A" / str(s), s, 2, args.steps, args.test_episodes)])
        t1 = time.perf_counter()
        for i in range(0, len(seeds), 2):
            finish([train(root / "B" / str(s), s, 1, args.steps, args.test_episodes) for s in seeds[i : i + 2]])
        t2 = time.perf_counter()
        same = all(same_results(root / "A" / str(s), root / "B" / str(s)) for s in seeds)
    a, b = t1 - t0, t2 - t1
    print(f"A  one job at a time, 2 workers each : {a:7.1f} s")
    print(f"B  two jobs at a time, 1 worker each : {b:7.1f} s")
    print(f"B's throughput over A's: {a / b:.2f}x; results identical: {same}")
    if not same:
        sys.exit("the two ways gave different results")


if __name__ == "__main__":
    main()
