"""Pick a primary comparison's arms from a tuning table's runs and size its seeds by power,
by the rules docs/decisions.md writes before the runs ("LunarLander and Pendulum: the primary
arms and their seeds"):

    python tools/primary_arms.py config/tuning/primary_small.tsv results/tuning \
        --alternative LunarLander-v3=greater Pendulum-v1=two-sided

Per env of the table: each variant's test means (run.json, 100 gymnasium episodes), their
interquartile mean; the tree arm is the tree variant with the highest IQM, the baseline arm
the best of the others (within `--tie` points: sigma0 0.5 first, then the simpler model);
then the power of the exact permutation test at `--level` for n = 10, 12, ..., 30 seeds per
arm, with the two arms' test means as pilot samples, and the seed count the rules give.
For the envs named by `--count-fallback` (the walkers; docs/decisions.md, "The count
fallback"), where the mean test would need more than 20 seeds per arm, the statistic becomes
the number of runs that walk (tree_es.study.primary.successes) with Fisher's exact test, and
its seed count the smallest n whose exact power at the pilots' walking shares is at least
`--power`. With `--budget-at STEPS` it also prints, per variant, the interquartile mean over
its runs of the incumbent's validation score at the end and at the last generation at or
below STEPS training steps (log.csv), which decides the walkers' budget (docs/decisions.md,
"stage 2 resized"). Prints markdown; reads run folders only (never trains).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd

from tree_es.experiments import Experiment, load_experiments
from tree_es.records import read_run_record
from tree_es.study.aggregate import OUTCOMES
from tree_es.study.power import count_power, permutation_power
from tree_es.study.primary import successes
from tree_es.study.stats import iqm

FALLBACK_ABOVE = 20  # seeds per arm the mean test may need before a walker falls back to counts

SIMPLER = {"linear": 0, "perceptron": 1, "constant": 2}  # leaf order for ties: the thesis's simplest first


def run_test_means(e: Experiment, root: Path) -> list[float]:
    """The test means of the experiment's finished runs, in seed order."""
    out = []
    for name, seed in e.runs():
        record = read_run_record(root / name / f"seed{seed}")
        if record is not None:
            out.append(float(record["test_mean"]))
    return out


def run_walks(e: Experiment, root: Path) -> list[bool]:
    """Whether each finished run of the experiment walks, by the pre-registered rule."""
    rows = []
    for name, seed in e.runs():
        record = read_run_record(root / name / f"seed{seed}")
        if record is not None:
            outcomes = record.get("test_outcomes") or {}
            rows.append({"test_mean": record["test_mean"], **{f"test_{k}": outcomes.get(k) for k in OUTCOMES}})
    return successes(pd.DataFrame(rows), "walks").tolist() if rows else []


def incumbent_at(e: Experiment, root: Path, steps: int) -> tuple[list[float], list[float]]:
    """Per finished run: the incumbent's validation score at the last generation at or below
    `steps` training steps, and at the end (log.csv's incumbent_val)."""
    at, end = [], []
    for name, seed in e.runs():
        folder = root / name / f"seed{seed}"
        if read_run_record(folder) is None:
            continue
        log = pd.read_csv(folder / "log.csv")
        before = log[log["env_steps"] <= steps]
        at.append(float(before["incumbent_val"].iloc[-1]) if len(before) else float("nan"))
        end.append(float(log["incumbent_val"].iloc[-1]))
    return at, end


def count_seeds(share_a: float, share_b: float, alternative: str, level: float, target: float) -> tuple[int, list]:
    """The smallest n in 10..30 (step 2) whose exact count-test power at these success shares
    is at least `target` (30 if none), and each n's power."""
    powers = []
    for n in range(10, 31, 2):
        power = count_power(share_a, share_b, n, n, level, alternative).power
        powers.append((n, power))
        if power >= target:
            return n, powers
    return 30, powers


def pick(variants: list[tuple[Experiment, list[float]]], tie: float) -> tuple[Experiment, list[float]]:
    """The variant with the highest IQM; within `tie` of it, sigma0 0.5, then the simpler one."""
    best = max(iqm(x) for _, x in variants)
    close = [(e, x) for e, x in variants if iqm(x) >= best - tie]

    def key(item: tuple[Experiment, list[float]]) -> tuple:
        c = item[0].config
        return (c.sigma0 != 0.5, c.model != "linear", SIMPLER.get(c.leaf, 9), -iqm(item[1]))

    return min(close, key=key)


def seeds_for(a: list[float], b: list[float], alternative: str, level: float, target: float) -> tuple[int, list]:
    """The smallest n in 10..30 (step 2) with power >= target (30 if none), and each n's power."""
    powers = []
    for n in range(10, 31, 2):
        p = permutation_power(a, b, n, n, level, alternative, studies=2000, seed=0, max_exact=0, draws=5000)
        powers.append((n, p.power))
        if p.power >= target:
            return n, powers
    return 30, powers


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("table", type=Path)
    p.add_argument("runs", type=Path, help="the folder of the table's run folders")
    p.add_argument("--alternative", nargs="+", required=True, help="ENV=greater|less|two-sided per env")
    p.add_argument("--level", type=float, default=0.0125, help="the test's level (Holm's first step of 4)")
    p.add_argument("--power", type=float, default=0.8)
    p.add_argument("--tie", type=float, default=1.0, help="points within which the tie rules decide")
    p.add_argument("--count-fallback", nargs="*", default=[], help="envs whose statistic may fall back to counts")
    p.add_argument("--budget-at", type=int, help="also compare the incumbents at this many steps with the end")
    args = p.parse_args(argv)
    sides = dict(item.split("=", 1) for item in args.alternative)
    by_env: dict[str, list[tuple[Experiment, list[float]]]] = {}
    for e in load_experiments(args.table, check_envs=False):
        by_env.setdefault(e.config.env, []).append((e, run_test_means(e, args.runs)))
    for env, variants in by_env.items():
        print(
            f"\n### {env}\n\n| variant | model | sigma0 | test means (seeds in order) | IQM |\n| --- | --- | ---: | --- | ---: |"
        )
        for e, x in variants:
            means = ", ".join(f"{v:.1f}" for v in x)
            print(f"| `{e.name}` | {e.label} | {e.config.sigma0:g} | {means} | {iqm(x):.1f} |")
        if args.budget_at:
            print(
                f"\n| variant | incumbent IQM at {args.budget_at:,} steps | at the end | gain |\n| --- | ---: | ---: | ---: |"
            )
            for e, _ in variants:
                at, end = incumbent_at(e, args.runs, args.budget_at)
                if at:
                    print(f"| `{e.name}` | {iqm(at):.1f} | {iqm(end):.1f} | {iqm(end) - iqm(at):+.1f} |")
        done = [(e, x) for e, x in variants if len(x) == e.seeds]
        if len(done) < len(variants):
            print(f"\n{len(variants) - len(done)} variant(s) not finished: no pick yet.")
            continue
        tree = pick([v for v in done if v[0].config.model == "tree"], args.tie)
        base = pick([v for v in done if v[0].config.model != "tree"], args.tie)
        n, powers = seeds_for(tree[1], base[1], sides[env], args.level, args.power)
        diff = float(np.mean(tree[1]) - np.mean(base[1]))
        print(
            f"\nTree arm `{tree[0].name}` (IQM {iqm(tree[1]):.1f}), baseline arm `{base[0].name}` "
            f"(IQM {iqm(base[1]):.1f}); pilot difference of means {diff:+.1f}. Power of the "
            f"{sides[env]} exact test at level {args.level:g}: "
            + ", ".join(f"n={k}: {v:.3f}" for k, v in powers)
            + f". Seeds per arm: {n}."
        )
        if env in args.count_fallback and n > FALLBACK_ABOVE:
            walks_a, walks_b = run_walks(tree[0], args.runs), run_walks(base[0], args.runs)
            share_a, share_b = float(np.mean(walks_a)), float(np.mean(walks_b))
            n, powers = count_seeds(share_a, share_b, sides[env], args.level, args.power)
            print(
                f"\nMore than {FALLBACK_ABOVE} seeds: the statistic falls back to runs that walk "
                f"(tree {sum(walks_a)}/{len(walks_a)}, baseline {sum(walks_b)}/{len(walks_b)}). Power of the "
                f"{sides[env]} Fisher test at level {args.level:g}: "
                + ", ".join(f"n={k}: {v:.3f}" for k, v in powers)
                + f". Seeds per arm: {n}."
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
