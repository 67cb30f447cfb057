"""Every number of the results chapter (thesis ch. 3) as a LaTeX macro, from results/summary.csv.

`write_numbers` writes paper/generated/numbers.tex, one ``\\newcommand`` per number;
`compute_numbers` returns them as a dict, built in parts: totals and the machine
(`global_macros`), the configuration in force (`config_macros`), per environment
(`env_macros`) and per model label on it (`label_macros`), the statistics
(`stats_macros`, from tree_es.study.stats), the reading across environments
(`across_macros`, with the comparisons in comparisons.py), how often trees grew (`growth_macros`) and, from results/curves.csv,
whether the learning curves had flattened (`curve_macros`). Every count of env steps is
training plus validation (tree_es.study.budget), with the parts in macros of their own. Every
macro but the growth comparison's reads the role model rows only
(tree_es.study.aggregate.main_runs). Macro names are built by tree_es.study.latex (see its
docstring and docs/paper.md).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import pandas as pd

from ...experiments import env_display
from .. import budget, flatness, growth, primary, stats
from ..aggregate import GROWTH_ROLE, TREE_PREFIX, best_run, main_runs, shown_run
from ..latex import (
    MISSING,
    fmt_duration,
    fmt_int,
    fmt_number,
    fmt_percent,
    fmt_seeds,
    fmt_signed,
    fmt_steps,
    isnan,
    join,
    label_macro,
    letters,
    newcommands,
    tex_escape,
    textsf,
    texttt,
)
from . import growth_prose, prose, setup_prose
from .comparisons import across_macros, comparison_macros, perceptron_matches_linear, primary_macros
from .data import (
    SOFTWARE,
    EnvFacts,
    column,
    env_facts,
    envs_in_order,
    hardware_info,
    labels_in_order,
    load_summary,
    median,
    numeric,
    runs_setup,
    single_leaf,
    software_versions,
    tree_runs,
)
from .prose import BASELINE_NAMES, BASELINES, EFFECT_PHRASES, READINGS, Effect, effect

Macros = dict[str, str]

CONFIG_MACROS = {
    "popsize": "int",
    "sigma0": "real",
    "episodes": "int",
    "patience": "int",
    "max_nodes": "int",
    "init_depth": "int",
    "growth": "text",
    "max_env_steps": "steps",
    "validate_every": "int",
    "val_episodes": "int",
    "test_episodes": "int",
    "growth_sigma": "real",
    "init_scale": "real",
    "hidden": "text",
    "min_delta": "real",
}
"""Config columns the setup prose names (macro ``\\Cfg`` + column), and how each is written.
Each is reported over the runs of the models it applies to (tree_es.config.applies)."""


def _total(x: pd.Series) -> float:
    """The sum of a column, NaN when any run lacks its number (an unknown part is no zero)."""
    x = numeric(x)
    return float(x.sum()) if len(x) and x.notna().all() else math.nan


def global_macros(frame: pd.DataFrame, hardware: Mapping[str, str], software: Mapping[str, str]) -> Macros:
    """Counts and totals over all runs, the machine and the package versions."""
    workers = numeric(column(frame, "workers")).fillna(1).clip(lower=1)
    wall = numeric(frame["wall_s"]).fillna(0)
    longest = wall.max() if len(wall) else math.nan
    m = {
        "NumRuns": str(len(frame)),
        "NumEnvs": str(len(envs_in_order(frame))),
        "NumExperiments": str(frame["experiment"].nunique()),
        "NumLabels": str(frame["label"].nunique()),
        "NumSeeds": str(frame["seed"].nunique()),
        "SeedRange": fmt_seeds(frame["seed"]),
        "SeedsByRow": setup_prose.seeds_by_row(frame),
        "NumSolved": str(int(frame["solved"].sum())),
        "TotalEnvSteps": fmt_steps(_total(column(frame, budget.STEPS))),
        "TotalTrainEnvSteps": fmt_steps(_total(frame["env_steps"])),
        "TotalValEnvSteps": fmt_steps(_total(column(frame, "val_env_steps"))),
        "TotalRunHours": fmt_number(wall.sum() / 3600, 1),
        "TotalWorkerHours": fmt_number((wall * workers).sum() / 3600, 1),
        "MedianRunMinutes": fmt_number(median(wall) / 60, 1),
        "LongestRunHours": fmt_number(longest / 3600, 2),
        "TotalRunTime": fmt_duration(wall.sum()),
        "TotalWorkerTime": fmt_duration((wall * workers).sum()),
        "MedianRunTime": fmt_duration(median(wall)),
        "LongestRunTime": fmt_duration(longest),
    }
    m["TimeSpent"] = setup_prose.time_spent(
        m["TotalRunTime"],
        m["MedianRunTime"],
        m["LongestRunTime"],
        m["TotalWorkerTime"] if (workers > 1).any() else None,
    )
    for key in ("cores", "cpu", "memory_gib", "os"):
        m["Hardware" + {"memory_gib": "MemoryGiB"}.get(key, key.capitalize())] = tex_escape(hardware.get(key, MISSING))
    for name in SOFTWARE:  # always all of them, so thesis.tex may name each
        m["Version" + letters(name)] = tex_escape(software.get(name, MISSING))
    m["EnvList"] = join([texttt(e) for e in envs_in_order(frame)])
    m["LabelList"] = join([textsf(lab) for lab in labels_in_order(frame["label"])])
    return m


def config_macros(frame: pd.DataFrame) -> Macros:
    """The configuration in force, in words: stop rule, growth choices, ``\\Cfg`` + column."""
    from ...config import applies

    trees = tree_runs(frame)
    m = {
        "StopRule": setup_prose.stop_rule(frame),
        "StagnationSignal": setup_prose.choice_phrase(trees, "stagnation", setup_prose.STAGNATION_PHRASES, "train"),
        "GrowthRestart": setup_prose.choice_phrase(trees, "growth_restart", setup_prose.RESTART_PHRASES, "cold"),
        "ObsScaling": setup_prose.obs_scaling_sentence(frame),
    }
    models = frame["label"].str.split("/").str[0]
    for name, kind in CONFIG_MACROS.items():
        rows = frame[models.map(lambda model, name=name: applies(name, model)).astype(bool)]
        m["Cfg" + letters(name)] = setup_prose.config_phrase(rows, name, kind)
    return m


def env_macros(e: str, group: pd.DataFrame, facts: EnvFacts) -> Macros:
    """One environment's counts, threshold, budget, best run and spaces (macro suffix `e`)."""
    best, shown = best_run(group), shown_run(group, group["slug"].iloc[0])
    wall = numeric(group["wall_s"])
    same, both = perceptron_matches_linear(group)
    return {
        f"EnvName{e}": texttt(group["env_key"].iloc[0]),
        f"Runs{e}": str(len(group)),
        f"Seeds{e}": fmt_seeds(group["seed"]),
        f"NumSeeds{e}": str(group["seed"].nunique()),
        f"Solved{e}": str(int(group["solved"].sum())),
        f"SolveThreshold{e}": fmt_number(median(column(group, "solve_threshold")), 0),
        f"Budget{e}": fmt_steps(median(column(group, "max_env_steps"))),
        f"MedianValEnvSteps{e}": fmt_steps(median(column(group, "val_env_steps"))),
        f"MedianEnvSteps{e}": fmt_steps(median(column(group, budget.STEPS))),
        f"BestTest{e}": fmt_number(best["test_mean"] if best is not None else math.nan, 1),
        f"BestTestLabel{e}": textsf(best["label"]) if best is not None else MISSING,
        f"BestTestSeed{e}": str(int(best["seed"])) if best is not None else MISSING,
        f"ShownRunLabel{e}": textsf(shown["label"]) if shown is not None else MISSING,
        f"ShownRunSeed{e}": str(int(shown["seed"])) if shown is not None else MISSING,
        f"ShownRunTest{e}": fmt_number(shown["test_mean"] if shown is not None else math.nan, 1),
        f"RunHours{e}": fmt_number(wall.sum() / 3600, 1),
        f"RunTime{e}": fmt_duration(wall.sum()),
        f"ActionSpace{e}": facts.action,
        f"NumObs{e}": str(facts.n_obs) if facts.n_obs is not None else MISSING,
        f"NumActions{e}": str(facts.n_act) if facts.n_act is not None else MISSING,
        f"PerceptronSameAsLinear{e}": str(same),
        f"PerceptronLinearPairs{e}": str(both),
        f"Outcomes{e}": prose.outcomes_sentence(group),
    }


def label_macros(el: str, g: pd.DataFrame, row: pd.Series) -> Macros:
    """One model label's numbers on one env (macro suffix `el`); `row` is its stats.summarize row."""
    solved, scores = g["solved"], numeric(g["test_mean"])
    return {
        f"Runs{el}": str(len(g)),
        f"Solved{el}": str(int(solved.sum())),
        f"SolvedFrac{el}": f"{int(solved.sum())}/{len(g)}",
        f"SolvedPct{el}": fmt_percent(solved.mean()),
        f"MeanTest{el}": fmt_number(row["mean"], 1),
        f"MedianTest{el}": fmt_number(row["median"], 1),
        f"StdTest{el}": fmt_number(scores.std(ddof=1), 1),
        f"IqmTest{el}": fmt_number(row["iqm"], 1),
        f"IqmLo{el}": fmt_number(row["iqm_lo"], 1),
        f"IqmHi{el}": fmt_number(row["iqm_hi"], 1),
        f"BestTest{el}": fmt_number(scores.max(), 1),
        f"MedianStepsToSolve{el}": fmt_steps(median(column(g, budget.STEPS_TO_SOLVE)[solved.values])),
        f"MedianTrainStepsToSolve{el}": fmt_steps(median(column(g, "steps_to_solve")[solved.values])),
        f"MedianMinutesToSolve{el}": fmt_number(median(column(g, "wall_to_solve")[solved.values]) / 60, 1),
        f"MedianEnvSteps{el}": fmt_steps(median(column(g, budget.STEPS))),
        f"MedianTrainEnvSteps{el}": fmt_steps(median(g["env_steps"])),
        f"MedianValEnvSteps{el}": fmt_steps(median(column(g, "val_env_steps"))),
        f"MedianGenerations{el}": fmt_int(median(column(g, "generations"))),
        f"MedianNodes{el}": fmt_number(median(column(g, "n_nodes")), 0),
        f"MedianNodesPruned{el}": fmt_number(median(column(g, "n_nodes_pruned")), 0),
        f"MedianDepth{el}": fmt_number(median(column(g, "depth")), 0),
        f"SingleLeaf{el}": str(int(single_leaf(g).sum())),
        f"MedianWeights{el}": fmt_int(median(column(g, "n_weights"))),
        f"RunHours{el}": fmt_number(numeric(g["wall_s"]).sum() / 3600, 2),
    }


def growth_macros(everything: pd.DataFrame) -> Macros:
    """How often trees grew, per env (``\\Growths`` + env: "2 of 5 runs grew") and across
    envs (``\\GrowthReading``); per env with growth variants, the comparison's counts."""
    counts = growth.growth_counts(everything)
    counts["env"] = [env_display(env, kw) for env, kw in zip(counts["env"], counts["env_kwargs"])]
    m: Macros = {"GrowthReading": growth_prose.growth_reading(counts)}
    for slug, g in counts.groupby("slug", sort=False):
        e = everything[everything["slug"] == slug]["env_id"].iloc[0]
        runs, grew = int(g["runs"].sum()), int(g["grew"].sum())
        m.update(
            {
                f"Growths{e}": growth.grew_text(runs, grew),
                f"GrowthRuns{e}": str(runs),
                f"GrewRuns{e}": str(grew),
                f"GrowthsTotal{e}": str(int(g["growths"].sum())),
            }
        )
    roles = everything["role"].fillna("model") if "role" in everything.columns else None
    variants = everything[roles == GROWTH_ROLE] if roles is not None else everything.iloc[0:0]
    for slug in dict.fromkeys(variants["slug"]):
        e = everything[everything["slug"] == slug]["env_id"].iloc[0]
        frame = growth.comparison_runs(everything, slug)
        grown = pd.to_numeric(column(frame, "growths"), errors="coerce").fillna(0).to_numpy() > 0
        same_budget, same_seeds = growth.equal_terms(frame)
        m[f"GrowthTerms{e}"] = growth_prose.growth_terms(same_budget, same_seeds, fmt_seeds(frame["seed"]))
        m[f"GrowthRepeats{e}"] = growth_prose.growth_repeats(growth.same_runs(frame))
        n = variants[variants["slug"] == slug]["experiment"].nunique()
        m.update(
            {
                f"NumGrowthVariants{e}": str(n),
                f"GrowthVariants{e}": f"{n} growth variant{'s' if n != 1 else ''}",
                f"GrowthComparisonGrew{e}": growth.grew_text(len(frame), int(grown.sum())),
            }
        )
    return m


CURVE_STATES = {"rising": "still rising", "flat": "flattened", "solved": "stopped on solving"}
"""``\\CurveState`` + env + label, per state of growth_prose.curves_at_end."""


def curve_macros(frame: pd.DataFrame, curves: pd.DataFrame | None) -> Macros:
    """Per environment, whether each model's validation curve had flattened at the end of the
    budget (tree_es.study.flatness.late_gains over its runs' curves.csv rows, pooled by label):
    ``\\CurveGainLastFifth`` and ``\\CurveGainFifthBefore`` + env + label (the IQM's change),
    ``\\CurveState`` + env + label (still rising, flattened) and the sentence ``\\CurvesAtEnd``
    + env. Without curves the sentences are empty and the numbers n/a."""
    m: Macros = {"FlatSharePct": fmt_percent(flatness.FLAT_SHARE)}
    runs = main_runs(curves) if curves is not None else None
    for env in envs_in_order(frame):
        group = frame[frame["env_key"] == env]
        e, slug = group["env_id"].iloc[0], group["slug"].iloc[0]
        labels = labels_in_order(group["label"])
        gains = pd.DataFrame(columns=["label", *flatness.LATE_COLUMNS])
        if runs is not None:
            c = runs[(runs["slug"] == slug) & runs["label"].isin(labels)]
            gains = flatness.late_gains(c, "label")
        said = []
        for label in labels:
            row = gains[gains["label"] == label]
            el = e + label_macro(label)
            gain = float(row["gain"].iloc[0]) if len(row) else math.nan
            before = float(row["gain_before"].iloc[0]) if len(row) else math.nan
            runs_of = group[group["label"] == label]
            solved = "stop_reason" in runs_of.columns and bool((runs_of["stop_reason"] == "solved").all())
            kind = "solved" if solved else ("rising" if len(row) and bool(row["rising"].iloc[0]) else "flat")
            state = MISSING if isnan(gain) else CURVE_STATES[kind]
            m[f"CurveGainLastFifth{el}"] = fmt_signed(gain)
            m[f"CurveGainFifthBefore{el}"] = fmt_signed(before)
            m[f"CurveState{el}"] = state
            if not isnan(gain):
                said.append((label, fmt_signed(gain), fmt_signed(before), kind))
        longest = numeric(column(group, budget.STEPS)).max()  # late_gains' steps: the longest run's
        m[f"CurvesAtEnd{e}"] = growth_prose.curves_at_end(said, fmt_steps(longest) if not isnan(longest) else None)
    return m


def compute_numbers(
    summary: pd.DataFrame,
    hardware: Mapping[str, str] | None = None,
    software: Mapping[str, str] | None = None,
    facts: Mapping[str, EnvFacts] | None = None,
    reps: int = 2000,
    alpha: float = 0.05,
    seed: int = 0,
    curves: pd.DataFrame | None = None,
    sanity_checks: Sequence[str] = (),
    family: primary.Family | None = None,
    demo: tuple[str, Sequence[str]] = ("", ()),
) -> Macros:
    """Macro name (without backslash) -> LaTeX text, for every number the chapter uses
    (`curves`: results/curves.csv, for `curve_macros`; `family`: the pre-registered primary
    family, tree_es.study.primary, none registered by default). Environments named in
    `sanity_checks` (as the chapter names them, e.g. CartPole-v1) keep their sections but are
    left out of the exploratory counts of the discussion. `demo` is the table this config
    trains and its experiments (the default config's demonstration); the chapter says which
    of the runs it reports those are."""
    everything = load_summary(summary)
    frame = main_runs(everything)
    used = runs_setup(frame)  # the machines the reported runs trained on, not the one running this
    m = global_macros(
        frame,
        hardware if hardware is not None else (used[0] if used else hardware_info()),
        software if software is not None else (used[1] if used else software_versions()),
    )
    m.update(config_macros(frame))
    keyed = frame.assign(env=frame["env_key"])
    summaries = stats.summarize(keyed, by=("env", "label"), reps=reps, alpha=alpha, seed=seed)
    improvements = stats.improvement_table(keyed, reps=reps, alpha=alpha, seed=seed)
    m["ConfidencePct"] = fmt_percent(1 - alpha)
    m["BootstrapReps"] = fmt_int(reps)
    m.update(primary_macros(frame, family or primary.Family(), seed))
    effects: dict[str, dict[str, Effect]] = {}
    discrete: list[str] = []
    for env in envs_in_order(frame):
        group = frame[frame["env_key"] == env]
        e = group["env_id"].iloc[0]
        f = (facts or {}).get(env) or env_facts(group["env"].iloc[0], group["env_kwargs"].iloc[0])
        discrete += [env] if f.action == "discrete" else []
        m.update(env_macros(e, group, f))
        for label in labels_in_order(group["label"]):
            row = summaries[(summaries["env"] == env) & (summaries["label"] == label)].iloc[0]
            m.update(label_macros(e + label_macro(label), group[group["label"] == label], row))
        more, effects[env] = comparison_macros(e, env, m, summaries, improvements)
        m.update(more)
    checks = [env for env in effects if env in set(sanity_checks)]
    evidence = {env: keys for env, keys in effects.items() if env not in checks}
    m.update(across_macros(frame, [env for env in discrete if env not in checks], evidence, len(checks)))
    m["SanityChecksReading"] = prose.sanity_checks_reading([texttt(env) for env in checks])
    table, names = demo
    m["DemoReading"] = prose.demo_reading(table, [n for n in names if n in set(frame["experiment"])], len(set(frame["experiment"])))
    m.update(growth_macros(everything))
    m.update(curve_macros(frame, curves))
    return m


def format_macros(numbers: Mapping[str, str], source: str = "results/summary.csv") -> str:
    """The macros as a LaTeX file of \\newcommand lines."""
    return newcommands(numbers, f"Generated by tree_es.study.paper.numbers from {source}; do not edit.")


def write_numbers(
    summary_csv: str | Path,
    out_tex: str | Path,
    hardware: Mapping[str, str] | None = None,
    software: Mapping[str, str] | None = None,
    reps: int = 2000,
    alpha: float = 0.05,
    seed: int = 0,
    facts: Mapping[str, EnvFacts] | None = None,
    curves_csv: str | Path | None = None,
    sanity_checks: Sequence[str] = (),
    primary_yaml: str | Path | None = None,
    demo: tuple[str, Sequence[str]] = ("", ()),
) -> Macros:
    """Write paper/generated/numbers.tex (one \\newcommand per number) and return the macros;
    without `curves_csv` the curves' sentences are empty, without `primary_yaml` (the primary
    family, config/primary.yaml) no comparison is registered."""
    curves = pd.read_csv(curves_csv) if curves_csv else None
    numbers = compute_numbers(
        pd.read_csv(summary_csv),
        hardware,
        software,
        facts,
        reps,
        alpha,
        seed,
        curves,
        sanity_checks,
        primary.load_family(primary_yaml),
        demo,
    )
    out = Path(out_tex)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(format_macros(numbers, Path(summary_csv).as_posix()))
    return numbers
