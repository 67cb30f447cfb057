"""Pick each walker arm's variant from the mechanism screen and write the stage-2 tuning table,
by the rule docs/decisions.md writes before the runs ("The walker screen, second part, and
stage 2 resized to the compute"):

    python tools/screen_pick.py config/tuning/walker_screen.tsv config/tuning/walker_screen2.tsv \
        results/tuning --out config/tuning/walker_stage2.tsv

Per arm (the tree, the linear policy, the MLP): every screen variant's test mean on its one
seed; the pick is the highest, except that within `--tie` points of it the variant with fewer
mechanisms on wins (shaping, a separable covariance and restarts count one each; a step size
is not a mechanism), then the arm's own step size (the base variant's), then the higher test
mean. The stage-2 table has each pick on BipedalWalker-v3 and BipedalWalkerHardcore-v3, seeds
2001-2005, 20 M training steps, every other setting as in the screen. Prints markdown; reads
run folders only (never trains).
"""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path

from tree_es.experiments import Experiment, load_experiments
from tree_es.records import read_run_record

ENVS = {"walker": "BipedalWalker-v3", "hardcore": "BipedalWalkerHardcore-v3"}
STAGE2 = {"seeds": "5", "first_seed": "2001", "max_env_steps": "20000000"}


def arm(e: Experiment) -> str:
    """The arm a screen variant belongs to: tree (with its leaf), linear or mlp."""
    c = e.config
    return f"tree/{c.leaf}" if c.model == "tree" else c.model


def mechanisms(e: Experiment) -> int:
    """How many of the screen's mechanisms the variant turns on."""
    c = e.config
    shaped = c.progress_steps > 0 or not math.isnan(c.fall_penalty)
    return int(shaped) + int(c.diagonal != 0) + int(c.restarts != "none")


def pick(variants: list[tuple[Experiment, float]], own_sigma0: float, tie: float) -> tuple[Experiment, float]:
    """The rule above on one arm's (variant, test mean) pairs."""
    best = max(x for _, x in variants)
    close = [(e, x) for e, x in variants if x >= best - tie]
    return min(close, key=lambda item: (mechanisms(item[0]), item[0].config.sigma0 != own_sigma0, -item[1]))


def stage2_rows(table: Path, picks: dict[str, Experiment]) -> tuple[list[str], list[list[str]]]:
    """The screen table's header and, per pick, its row on each walker with the stage-2 seeds and budget."""
    lines = [line for line in table.read_text().splitlines() if line and not line.startswith("#")]
    header, *rows = list(csv.reader(lines, delimiter="\t"))
    by_name = {row[0]: row for row in rows}
    out = []
    for name, e in picks.items():
        row = dict(zip(header, by_name[e.name]))
        for key, env in ENVS.items():
            new = {**row, **STAGE2, "experiment": f"stage2_{key}_{name}", "env": env}
            out.append([new[h] for h in header])
    return header, out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("tables", nargs="+", type=Path, help="the screen's tuning tables, then the runs folder")
    p.add_argument("--out", type=Path, help="write the stage-2 table here")
    p.add_argument("--tie", type=float, default=20.0)
    args = p.parse_args()
    *tables, root = args.tables
    variants: dict[str, list[tuple[Experiment, float]]] = {}
    source: dict[str, Path] = {}
    for table in tables:
        for e in load_experiments(table, check_envs=False):
            record = read_run_record(root / e.name / f"seed{e.first_seed}")
            if record is None:
                print(f"{e.name}: no finished run, left out")
                continue
            variants.setdefault(arm(e), []).append((e, float(record["test_mean"])))
            source[e.name] = table
    picks = {}
    for name, vs in variants.items():
        base = min(vs, key=lambda item: mechanisms(item[0]))[0]
        chosen, score = pick(vs, base.config.sigma0, args.tie)
        print(f"\n### {name}\n\n| variant | mechanisms | sigma0 | test mean |\n| --- | ---: | ---: | ---: |")
        for e, x in sorted(vs, key=lambda item: -item[1]):
            print(f"| `{e.name}` | {mechanisms(e)} | {e.config.sigma0:g} | {x:.1f} |")
        print(f"\nPick: `{chosen.name}` ({score:.1f}).")
        picks[name.replace("/", "_")] = chosen
    if args.out:
        tables_of = {source[e.name] for e in picks.values()}
        rows = []
        header: list[str] = []
        for table in sorted(tables_of):
            h, r = stage2_rows(table, {k: e for k, e in picks.items() if source[e.name] == table})
            header = header or h
            rows += [[dict(zip(h, row)).get(col, "") for col in header] for row in r]
        text = "\t".join(header) + "\n" + "".join("\t".join(row) + "\n" for row in rows)
        args.out.write_text(text)
        print(f"\n{len(rows)} rows written to {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
