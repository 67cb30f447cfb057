"""Print docs/walker.md's table of shipped runs (one row per experiment) from their run.json files.

    python tools/walker_table.py config/walker.tsv config/growth_walker.tsv

A row per experiment of the given tables, in table order: the seeds that have a run.json, the
test mean of each (100 gymnasium episodes), nodes, growths, training + validation env steps and
the training wall time that run.json records. Seeds without a run are counted as missing.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from tree_es.experiments import load_experiments

RUNS = Path("results/runs")


def rows(tables: list[str]) -> list[str]:
    """The markdown rows of the table, header first."""
    out = [
        "| experiment | model | seeds done | test mean per seed (100 gymnasium episodes) | nodes | growths "
        "| steps (train + validation) | wall per run |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for table in tables:
        for e in load_experiments(Path(table), check_envs=False):
            seeds = [s for _, s in e.runs()]
            found = [(s, RUNS / e.name / f"seed{s}" / "run.json") for s in seeds]
            recs = [(s, json.loads(p.read_text())) for s, p in found if p.exists()]
            done = ", ".join(str(s) for s, _ in recs)
            cells = [
                f"`{e.name}`",
                e.label,
                f"{len(recs)} of {len(seeds)} (seeds {done})",
                ", ".join(f"{r['test_mean']:.1f}" for _, r in recs),
                ", ".join(str(r["n_nodes"]) for _, r in recs),
                ", ".join(str(r["growths"]) for _, r in recs),
                ", ".join(f"{(r['env_steps'] + r['val_env_steps']) / 1e6:.2f} M" for _, r in recs),
                ", ".join(f"{r['wall_s'] / 60:.1f} min" for _, r in recs),
            ]
            out.append("| " + " | ".join(cells) + " |")
    return out


if __name__ == "__main__":
    print("\n".join(rows(sys.argv[1:] or ["config/walker.tsv", "config/growth_walker.tsv"])))
