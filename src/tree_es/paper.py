"""Numbers and generated sections of the results chapter (thesis chapter 3, "Experiments").

Every number the chapter's prose shows comes from ``results/summary.csv`` through this
module: ``write_numbers`` writes ``paper/generated/numbers.tex``, one ``\\newcommand`` per
number; ``write_setup`` writes the environment list of the setup section, and
``write_sections`` one results section per environment (figure includes, table inputs and
sentences whose numbers and wording follow the data). ``paper/thesis.tex`` only
``\\input``s these files, so the chapter fits whichever environments and models a config
runs.

Macro names are letters only (TeX control words cannot hold digits or dashes), built from
three parts, quantity first: ``\\SolvedPct`` + environment + label, e.g.
``\\SolvedPctLunarLanderVThreeTreeLinear``. Environment ids and labels are cut at every
character that is neither letter nor digit, each piece is capitalised, and each run of
digits is spelled out in words: ``LunarLander-v3`` -> ``LunarLanderVThree``,
``BipedalWalkerHardcore-v3`` -> ``BipedalWalkerHardcoreVThree``, ``tree/linear`` ->
``TreeLinear``, ``mlp`` -> ``Mlp``. Environment keyword arguments are appended as their
key (``True``), ``Not`` + key (``False``) or key + value, so ``LunarLander-v3`` with
``{"continuous": true}`` is ``LunarLanderVThreeContinuous``. See docs/paper.md for the full
list of macros.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import platform
import re
import shutil
import subprocess
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from tree_es import stats
from tree_es.config import TrainConfig
from tree_es.experiments import env_display, env_slug

TREE_PREFIX = "tree/"
BASELINES = ("linear", "mlp")
LABEL_ORDER = ("tree/constant", "tree/linear", "tree/perceptron", "linear", "mlp")
MISSING = "n/a"
"""What a macro expands to when its number does not exist (e.g. no run solved the task)."""

VERDICTS = {
    "better": "outperformed",
    "worse": "was outperformed by",
    "tie": "was indistinguishable from",
    "none": "could not be compared with",
}
"""Verb phrase for "the tree ... the baseline", chosen from the probability-of-improvement CI.

A CI entirely above 0.5 means the tree scores higher than the baseline more often than not;
entirely below 0.5 the reverse; a CI containing 0.5 means the seeds cannot tell them apart.
"""


# -- names ---------------------------------------------------------------------------------

_ONES = "Zero One Two Three Four Five Six Seven Eight Nine Ten Eleven Twelve Thirteen Fourteen " \
    "Fifteen Sixteen Seventeen Eighteen Nineteen".split()
_TENS = "_ _ Twenty Thirty Forty Fifty Sixty Seventy Eighty Ninety".split()


def spell_number(n: int) -> str:
    """A non-negative integer in CamelCase words: 3 -> Three, 21 -> TwentyOne, 100 -> OneHundred."""
    if n < 0:
        raise ValueError(f"spell_number: expected n >= 0, got {n}")
    if n < 20:
        return _ONES[n]
    if n < 100:
        return _TENS[n // 10] + (_ONES[n % 10] if n % 10 else "")
    if n < 1000:
        return _ONES[n // 100] + "Hundred" + (spell_number(n % 100) if n % 100 else "")
    if n < 1_000_000:
        return spell_number(n // 1000) + "Thousand" + (spell_number(n % 1000) if n % 1000 else "")
    return "".join(_ONES[int(d)] for d in str(n))


def letters(text: str) -> str:
    """Letters-only CamelCase of any text: pieces capitalised, digit runs spelled out."""
    parts = re.findall(r"[A-Za-z]+|\d+", str(text))
    return "".join(spell_number(int(p)) if p.isdigit() else p[0].upper() + p[1:] for p in parts)


def _kwargs(env_kwargs: Any) -> dict:
    if isinstance(env_kwargs, Mapping):
        return dict(env_kwargs)
    if env_kwargs is None or (isinstance(env_kwargs, float) and math.isnan(env_kwargs)):
        return {}
    text = str(env_kwargs).strip()
    return json.loads(text) if text else {}


def env_macro(env: str, env_kwargs: Any = None) -> str:
    """Letters-only name of an environment with its keyword arguments (see the module doc)."""
    out = letters(env)
    for key, value in sorted(_kwargs(env_kwargs).items()):
        if value is True:
            out += letters(key)
        elif value is False:
            out += "Not" + letters(key)
        else:
            out += letters(key) + letters(str(value).replace(".", " Point ").replace("-", " Minus "))
    return out


def label_macro(label: str) -> str:
    """Letters-only name of a model label: tree/linear -> TreeLinear, mlp -> Mlp."""
    return letters(label)


# -- formatting ----------------------------------------------------------------------------

_TEX_SPECIAL = {
    "\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_",
    "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}",
}


def tex_escape(text: str) -> str:
    """Text safe for LaTeX's text mode."""
    return "".join(_TEX_SPECIAL.get(c, c) for c in str(text))


def _isnan(x: Any) -> bool:
    try:
        return x is None or math.isnan(float(x))
    except (TypeError, ValueError):
        return True


def fmt_number(x: Any, digits: int = 1) -> str:
    """A real number with `digits` decimals; minus signs typeset as such; NaN -> n/a."""
    if _isnan(x):
        return MISSING
    text = f"{float(x):.{digits}f}"
    if text.startswith("-") and float(text) == 0:
        text = text[1:]
    return text.replace("-", r"\ensuremath{-}")


def fmt_int(n: Any) -> str:
    """An integer with thin spaces between thousands: 1234567 -> 1\\,234\\,567."""
    if _isnan(n):
        return MISSING
    return f"{int(round(float(n))):,}".replace(",", r"\,").replace("-", r"\ensuremath{-}")


def fmt_steps(n: Any) -> str:
    """A count of environment steps: grouped below a million, else 1.23 million."""
    if _isnan(n):
        return MISSING
    n = float(n)
    return fmt_int(n) if abs(n) < 1e6 else f"{n / 1e6:.2f} million"


def fmt_duration(seconds: Any) -> str:
    """A duration with its unit: 42 seconds, 12.5 minutes, 3.2 hours."""
    if _isnan(seconds):
        return MISSING
    seconds = float(seconds)
    if seconds < 90:
        return f"{seconds:.0f} second" + ("" if round(seconds) == 1 else "s")
    if seconds < 90 * 60:
        return f"{seconds / 60:.1f} minutes"
    return f"{seconds / 3600:.1f} hours"


def fmt_percent(fraction: Any) -> str:
    """A fraction as a whole percent: 0.4 -> 40\\%."""
    return MISSING if _isnan(fraction) else f"{round(100 * float(fraction))}\\%"


def fmt_seeds(seeds: Iterable[int]) -> str:
    """A set of seeds: a range when contiguous (0--9), else a comma list."""
    seeds = sorted({int(s) for s in seeds})
    if not seeds:
        return MISSING
    if len(seeds) > 2 and seeds == list(range(seeds[0], seeds[-1] + 1)):
        return f"{seeds[0]}--{seeds[-1]}"
    return _join([str(s) for s in seeds])


def verdict(lo: float, hi: float) -> str:
    """Key of VERDICTS for a probability-of-improvement CI [lo, hi]."""
    if _isnan(lo) or _isnan(hi):
        return "none"
    if lo > 0.5:
        return "better"
    if hi < 0.5:
        return "worse"
    return "tie"


# -- loading -------------------------------------------------------------------------------

REQUIRED = ("experiment", "env", "label", "seed", "test_mean", "solved", "env_steps", "wall_s")


def _bool(x: Any) -> bool:
    if isinstance(x, str):
        return x.strip().lower() in ("true", "1", "yes")
    return bool(x) and not _isnan(x)


def load_summary(path: str | Path | pd.DataFrame) -> pd.DataFrame:
    """Read summary.csv and add env_key (display name), env_id (macro part), label_id, slug."""
    frame = path.copy() if isinstance(path, pd.DataFrame) else pd.read_csv(path)
    missing = [c for c in REQUIRED if c not in frame.columns]
    if missing:
        raise KeyError(f"summary has no column(s) {missing}; it has {list(frame.columns)}")
    if "env_kwargs" not in frame.columns:
        frame["env_kwargs"] = ""
    frame["env_kwargs"] = frame["env_kwargs"].fillna("").astype(str)
    frame["solved"] = frame["solved"].map(_bool)
    frame["env_key"] = [env_display(e, k) for e, k in zip(frame["env"], frame["env_kwargs"])]
    frame["env_id"] = [env_macro(e, k) for e, k in zip(frame["env"], frame["env_kwargs"])]
    frame["slug"] = [env_slug(e, k) for e, k in zip(frame["env"], frame["env_kwargs"])]
    frame["label_id"] = frame["label"].map(label_macro)
    clash = frame.groupby("env_id")["env_key"].nunique()
    if (clash > 1).any():
        raise ValueError(f"environments map to the same macro name: {list(clash[clash > 1].index)}")
    return frame


def envs_in_order(frame: pd.DataFrame) -> list[str]:
    """Environment keys in the order they first appear in the summary."""
    return list(dict.fromkeys(frame["env_key"]))


def labels_in_order(labels: Iterable[str]) -> list[str]:
    """Labels in the thesis's order (trees, then baselines), unknown ones last."""
    labels = list(dict.fromkeys(labels))
    known = [lab for lab in LABEL_ORDER if lab in labels]
    return known + sorted(lab for lab in labels if lab not in LABEL_ORDER)


# -- environment facts ---------------------------------------------------------------------


@dataclass(frozen=True)
class EnvFacts:
    """What the setup section says about an environment's spaces."""

    action: str  # "discrete" or "continuous" (or "unknown" if it cannot be made)
    n_obs: int | None
    n_act: int | None


def env_facts(env: str, env_kwargs: Any = None) -> EnvFacts:
    """Observation and action dimensions of an environment, read from Gymnasium."""
    try:
        import gymnasium as gym

        e = gym.make(env, **_kwargs(env_kwargs))
        try:
            obs, act = e.observation_space, e.action_space
        finally:
            e.close()
    except Exception:  # an env this machine cannot build: the prose says less
        return EnvFacts("unknown", None, None)
    n_obs = int(np.prod(obs.shape)) if obs.shape else None
    if isinstance(act, gym.spaces.Discrete):
        return EnvFacts("discrete", n_obs, int(act.n))
    return EnvFacts("continuous", n_obs, int(np.prod(act.shape)))


# -- hardware and software -----------------------------------------------------------------


def hardware_info() -> dict[str, str]:
    """Cores, CPU model, memory and OS of this machine (the one that ran the pipeline)."""
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    mem = MISSING
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                mem = f"{int(line.split()[1]) / 2**20:.0f}"
                break
    except OSError:
        pass
    return {
        "cores": str(os.cpu_count() or MISSING),
        "cpu": re.sub(r"\s+", " ", model),
        "memory_gib": mem,
        "os": f"{platform.system()} {platform.release()}",
    }


SOFTWARE = ("python", "numpy", "gymnasium", "cma", "snakemake", "tree-es")


def software_versions() -> dict[str, str]:
    """Versions of the packages the runs depend on, as installed here."""
    out = {"python": platform.python_version()}
    for name in SOFTWARE[1:]:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = MISSING
    return out


# -- the numbers ---------------------------------------------------------------------------


def _median(x: pd.Series) -> float:
    x = pd.to_numeric(x, errors="coerce").dropna()
    return float(x.median()) if len(x) else math.nan


def _col(group: pd.DataFrame, name: str) -> pd.Series:
    return group[name] if name in group.columns else pd.Series([math.nan] * len(group), dtype=float)


def best_tree_label(frame: pd.DataFrame, env_key: str, summaries: pd.DataFrame) -> str | None:
    """The tree label with the highest IQM test score on an env (ties: the thesis's order)."""
    rows = summaries[(summaries["env"] == env_key) & summaries["label"].str.startswith(TREE_PREFIX)]
    rows = rows.dropna(subset=["iqm"])
    if rows.empty:
        return None
    order = {lab: i for i, lab in enumerate(labels_in_order(rows["label"]))}
    rows = rows.assign(_o=rows["label"].map(order)).sort_values(["iqm", "_o"], ascending=[False, True])
    return str(rows["label"].iloc[0])


def best_run(group: pd.DataFrame) -> pd.Series | None:
    """The run with the highest test score (ties: first in the summary, then lowest seed).

    The same rule as tree_es.figures.best_run, so the text, the best-tree figure and the
    rollout pictures name the same run.
    """
    frame = group.assign(_t=pd.to_numeric(group["test_mean"], errors="coerce")).dropna(subset=["_t"])
    if frame.empty:
        return None
    return frame.sort_values(["_t", "seed"], ascending=[False, True], kind="stable").iloc[0].drop("_t")


def perceptron_matches_linear(group: pd.DataFrame) -> tuple[int, int]:
    """(seeds where tree/perceptron and tree/linear ended equal, seeds both ran).

    Equal means the same test score, env steps and generations: on a Discrete action space
    the action is the argmax of the leaf's outputs, and a sigmoid is monotone, so a
    perceptron leaf picks the action a linear leaf with the same weights picks, and the
    two runs (same seed, same initial weights) coincide generation by generation.
    """
    cols = [c for c in ("test_mean", "env_steps", "generations") if c in group.columns]
    # Pair runs whose whole config but the leaf agrees (an ablation may vary other fields).
    keys = [f.name for f in dataclasses.fields(TrainConfig) if f.name not in ("leaf", "seed")]
    keys = [k for k in keys if k in group.columns] + ["seed"]
    pairs = group[group["label"] == "tree/perceptron"][keys + cols].merge(
        group[group["label"] == "tree/linear"][keys + cols], on=keys, suffixes=("_p", "_l")
    )
    same = pairs[[f"{c}_p" for c in cols]].to_numpy() == pairs[[f"{c}_l" for c in cols]].to_numpy()
    return int(same.all(axis=1).sum()), len(pairs)


def compute_numbers(
    summary: pd.DataFrame,
    hardware: Mapping[str, str] | None = None,
    software: Mapping[str, str] | None = None,
    facts: Mapping[str, EnvFacts] | None = None,
    reps: int = 2000,
    alpha: float = 0.05,
    seed: int = 0,
) -> dict[str, str]:
    """Macro name (without backslash) -> LaTeX text, for every number the chapter uses."""
    frame = load_summary(summary)
    hardware = hardware_info() if hardware is None else hardware
    software = software_versions() if software is None else software
    envs = envs_in_order(frame)
    m: dict[str, str] = {}

    # Global counts and totals.
    workers = pd.to_numeric(_col(frame, "workers"), errors="coerce").fillna(1).clip(lower=1)
    wall = pd.to_numeric(frame["wall_s"], errors="coerce").fillna(0)
    m["NumRuns"] = str(len(frame))
    m["NumEnvs"] = str(len(envs))
    m["NumExperiments"] = str(frame["experiment"].nunique())
    m["NumLabels"] = str(frame["label"].nunique())
    m["NumSeeds"] = str(frame["seed"].nunique())
    m["SeedRange"] = fmt_seeds(frame["seed"])
    m["NumSolved"] = str(int(frame["solved"].sum()))
    m["TotalEnvSteps"] = fmt_steps(pd.to_numeric(frame["env_steps"], errors="coerce").sum())
    m["TotalRunHours"] = fmt_number(wall.sum() / 3600, 1)
    m["TotalCpuHours"] = fmt_number((wall * workers).sum() / 3600, 1)
    m["MedianRunMinutes"] = fmt_number(_median(wall) / 60, 1)
    m["LongestRunHours"] = fmt_number(wall.max() / 3600 if len(wall) else math.nan, 2)
    m["TotalRunTime"] = fmt_duration(wall.sum())
    m["TotalCpuTime"] = fmt_duration((wall * workers).sum())
    m["MedianRunTime"] = fmt_duration(_median(wall))
    m["LongestRunTime"] = fmt_duration(wall.max() if len(wall) else math.nan)
    m["HardwareCores"] = tex_escape(hardware.get("cores", MISSING))
    m["HardwareCpu"] = tex_escape(hardware.get("cpu", MISSING))
    m["HardwareMemoryGiB"] = tex_escape(hardware.get("memory_gib", MISSING))
    m["HardwareOs"] = tex_escape(hardware.get("os", MISSING))
    for name in SOFTWARE:  # always all of them, so thesis.tex may name each
        m["Version" + letters(name)] = tex_escape(software.get(name, MISSING))
    m["EnvList"] = _join([rf"\texttt{{{tex_escape(e)}}}" for e in envs])
    m["LabelList"] = _join([rf"\textsf{{{tex_escape(lab)}}}" for lab in labels_in_order(frame["label"])])

    m["StopRule"] = stop_rule(frame)
    trees = frame[frame["label"].str.startswith(TREE_PREFIX)]
    m["StagnationSignal"] = choice_phrase(trees, "stagnation", STAGNATION_PHRASES, "train")
    m["GrowthRestart"] = choice_phrase(trees, "growth_restart", RESTART_PHRASES, "cold")
    m["ObsScaling"] = obs_scaling_sentence(frame)
    for column, what in CONFIG_MACROS.items():
        rows = frame
        if column in TREE_ONLY:
            rows = frame[frame["label"].str.startswith(TREE_PREFIX)]
        elif column == "hidden":
            rows = frame[frame["label"] == "mlp"]
        m["Cfg" + letters(column)] = config_phrase(rows, column, what)

    # Per (env, label) statistics over seeds; IQM CIs and P(improvement) from stats.
    keyed = frame.assign(env=frame["env_key"])
    summaries = stats.summarize(keyed, by=("env", "label"), reps=reps, alpha=alpha, seed=seed)
    improvements = stats.improvement_table(keyed, reps=reps, alpha=alpha, seed=seed)
    m["ConfidencePct"] = fmt_percent(1 - alpha)
    m["BootstrapReps"] = fmt_int(reps)
    counts: dict[str, dict[str, list[str]]] = {"better": {}, "worse": {}, "tie": {}, "none": {}}
    readings: list[str] = []
    for env in envs:
        group = frame[frame["env_key"] == env]
        e = group["env_id"].iloc[0]
        best = best_run(group)
        m[f"EnvName{e}"] = rf"\texttt{{{tex_escape(env)}}}"
        m[f"Runs{e}"] = str(len(group))
        m[f"Seeds{e}"] = fmt_seeds(group["seed"])
        m[f"NumSeeds{e}"] = str(group["seed"].nunique())
        m[f"Solved{e}"] = str(int(group["solved"].sum()))
        m[f"SolveThreshold{e}"] = fmt_number(_median(_col(group, "solve_threshold")), 0)
        m[f"Budget{e}"] = fmt_steps(_median(_col(group, "max_env_steps")))
        m[f"BestTest{e}"] = fmt_number(best["test_mean"] if best is not None else math.nan, 1)
        m[f"BestTestLabel{e}"] = rf"\textsf{{{tex_escape(best['label'])}}}" if best is not None else MISSING
        m[f"BestTestSeed{e}"] = str(int(best["seed"])) if best is not None else MISSING
        m[f"RunHours{e}"] = fmt_number(pd.to_numeric(group["wall_s"], errors="coerce").sum() / 3600, 1)
        m[f"RunTime{e}"] = fmt_duration(pd.to_numeric(group["wall_s"], errors="coerce").sum())
        f = (facts or {}).get(env) or env_facts(group["env"].iloc[0], group["env_kwargs"].iloc[0])
        m[f"ActionSpace{e}"] = f.action
        m[f"NumObs{e}"] = str(f.n_obs) if f.n_obs is not None else MISSING
        m[f"NumActions{e}"] = str(f.n_act) if f.n_act is not None else MISSING
        same, both = perceptron_matches_linear(group)
        m[f"PerceptronSameAsLinear{e}"] = str(same)
        m[f"PerceptronLinearPairs{e}"] = str(both)

        for label in labels_in_order(group["label"]):
            g = group[group["label"] == label]
            el = e + label_macro(label)
            row = summaries[(summaries["env"] == env) & (summaries["label"] == label)].iloc[0]
            solved = g["solved"]
            m[f"Runs{el}"] = str(len(g))
            m[f"Solved{el}"] = str(int(solved.sum()))
            m[f"SolvedFrac{el}"] = f"{int(solved.sum())}/{len(g)}"
            m[f"SolvedPct{el}"] = fmt_percent(solved.mean())
            m[f"MeanTest{el}"] = fmt_number(row["mean"], 1)
            m[f"MedianTest{el}"] = fmt_number(row["median"], 1)
            m[f"StdTest{el}"] = fmt_number(pd.to_numeric(g["test_mean"], errors="coerce").std(ddof=1), 1)
            m[f"IqmTest{el}"] = fmt_number(row["iqm"], 1)
            m[f"IqmLo{el}"] = fmt_number(row["iqm_lo"], 1)
            m[f"IqmHi{el}"] = fmt_number(row["iqm_hi"], 1)
            m[f"BestTest{el}"] = fmt_number(pd.to_numeric(g["test_mean"], errors="coerce").max(), 1)
            m[f"MedianStepsToSolve{el}"] = fmt_steps(_median(_col(g, "steps_to_solve")[solved.values]))
            m[f"MedianMinutesToSolve{el}"] = fmt_number(_median(_col(g, "wall_to_solve")[solved.values]) / 60, 1)
            m[f"MedianEnvSteps{el}"] = fmt_steps(_median(g["env_steps"]))
            m[f"MedianGenerations{el}"] = fmt_int(_median(_col(g, "generations")))
            m[f"MedianNodes{el}"] = fmt_number(_median(_col(g, "n_nodes")), 0)
            m[f"MedianNodesPruned{el}"] = fmt_number(_median(_col(g, "n_nodes_pruned")), 0)
            m[f"MedianDepth{el}"] = fmt_number(_median(_col(g, "depth")), 0)
            m[f"MedianWeights{el}"] = fmt_int(_median(_col(g, "n_weights")))
            m[f"RunHours{el}"] = fmt_number(pd.to_numeric(g["wall_s"], errors="coerce").sum() / 3600, 2)

        rows = improvements[improvements["env"] == env]
        for r in rows.itertuples():
            pair = f"{e}{label_macro(r.label_x)}Vs{label_macro(r.label_y)}"
            m[f"Poi{pair}"] = fmt_number(r.poi, 2)
            m[f"PoiLo{pair}"] = fmt_number(r.poi_lo, 2)
            m[f"PoiHi{pair}"] = fmt_number(r.poi_hi, 2)
            m[f"Verdict{pair}"] = VERDICTS[verdict(r.poi_lo, r.poi_hi)]

        # The best tree variant against each baseline: the headline comparison per env.
        tree = best_tree_label(frame, env, summaries)
        m[f"BestTree{e}"] = rf"\textsf{{{tex_escape(tree)}}}" if tree else MISSING
        keys: dict[str, str] = {}
        tree_row = summaries[(summaries["env"] == env) & (summaries["label"] == tree)]
        m[f"BestTreeIqm{e}"] = fmt_number(tree_row["iqm"].iloc[0] if len(tree_row) else math.nan, 1)
        for base in BASELINES:  # always defined, so the discussion may name them
            m.setdefault(f"IqmTest{e}{label_macro(base)}", MISSING)
        for base in BASELINES:
            r = rows[(rows["label_x"] == tree) & (rows["label_y"] == base)]
            lo, hi, poi = (r["poi_lo"].iloc[0], r["poi_hi"].iloc[0], r["poi"].iloc[0]) if len(r) else (math.nan,) * 3
            key = verdict(lo, hi)
            b = label_macro(base)
            m[f"TreeVs{b}Verdict{e}"] = VERDICTS[key]
            m[f"TreeVs{b}Poi{e}"] = fmt_number(poi, 2)
            m[f"TreeVs{b}PoiLo{e}"] = fmt_number(lo, 2)
            m[f"TreeVs{b}PoiHi{e}"] = fmt_number(hi, 2)
            counts[key].setdefault(base, []).append(env)
            keys[base] = key
        m[f"Comparison{e}"], m[f"IqmComparison{e}"] = _comparison(e, tree, keys, m)
        absent = [BASELINE_NAMES[b].removeprefix("the ") for b in BASELINES if keys.get(b, "none") == "none"]
        m[f"MissingBaselines{e}"] = (
            f"No run of the {' or the '.join(absent)} was made on this environment." if tree and absent else ""
        )
        readings.append(_reading(keys))
        m[f"HypothesisReading{e}"] = READINGS[readings[-1]]

    # Trees overall, and the perceptron = linear check over all discrete envs.
    trees = frame[frame["label"].str.startswith(TREE_PREFIX)]
    m["MedianNodesTrees"] = fmt_number(_median(_col(trees, "n_nodes")), 0)
    m["MaxNodesTrees"] = fmt_number(pd.to_numeric(_col(trees, "n_nodes"), errors="coerce").max(), 0)
    same = both = 0
    for env in envs:
        if m[f"ActionSpace{frame.loc[frame['env_key'] == env, 'env_id'].iloc[0]}"] == "discrete":
            a, b = perceptron_matches_linear(frame[frame["env_key"] == env])
            same, both = same + a, both + b
    m["PerceptronSameAsLinear"] = str(same)
    m["PerceptronLinearPairs"] = str(both)
    if both == 0:
        m["PerceptronLinearReading"] = "no run pair of this configuration tests it"
    elif same == both:
        m["PerceptronLinearReading"] = f"the data bear this out: the two ended identical in all {both} seeds compared"
    else:
        m["PerceptronLinearReading"] = (
            f"yet the two ended identical in only {same} of {both} seeds compared, so the runs differ "
            "in something the argument does not cover, such as floating-point rounding in the two leaf functions"
        )

    # How the hypothesis fares across envs.
    for base in BASELINES:
        b = label_macro(base)
        for key, word in (("better", "Beats"), ("tie", "Ties"), ("worse", "Loses"), ("none", "Lacks")):
            m[f"NumEnvsTree{word}{b}"] = str(len(counts[key].get(base, [])))
        m[f"NumEnvsWith{b}"] = str(len(envs) - len(counts["none"].get(base, [])))
        m[f"EnvsTreeBeats{b}"] = _join([rf"\texttt{{{tex_escape(x)}}}" for x in counts["better"].get(base, [])]) or "none"
    m["HypothesisVerdict"] = _hypothesis(readings)
    return m


CONFIG_MACROS = {
    "popsize": "int", "sigma0": "real", "episodes": "int", "patience": "int", "max_nodes": "int",
    "init_depth": "int", "growth": "text", "max_env_steps": "steps", "validate_every": "int",
    "val_episodes": "int", "test_episodes": "int", "growth_sigma": "real", "init_scale": "real",
    "hidden": "text", "min_delta": "real",
}
"""Config columns the setup prose names (macro ``\\Cfg`` + column), and how each is written."""


TREE_ONLY = ("init_depth", "growth", "patience", "max_nodes", "growth_sigma", "min_delta")
"""Config columns that only matter for trees (the setup prose reports them over tree runs)."""


def stop_rule(frame: pd.DataFrame) -> str:
    """How runs stopped besides the budget: on solving (validation), in all, some or no runs."""
    on = frame["stop_on_solve"].map(_bool) if "stop_on_solve" in frame.columns else pd.Series([True] * len(frame))
    solve = "as soon as its incumbent reached the solve threshold on the validation episodes"
    if on.all():
        return solve + ", or else"
    if on.any():
        return f"(in the experiments set to stop on solving) {solve}, or else"
    return ""


STAGNATION_PHRASES = {
    "train": "the best training score",
    "validation": "the validation score on the fixed validation episodes",
}
RESTART_PHRASES = {
    "cold": "CMA-ES restarts from the grown weight vector with a fresh covariance and the "
    "initial step size",
    "warm": "CMA-ES continues from the grown weight vector with the step size and covariance "
    "it had learned, the copied nodes inheriting those of the leaf they copy",
}


def choice_phrase(frame: pd.DataFrame, column: str, phrases: Mapping[str, str], default: str) -> str:
    """The phrase of a config choice in force; per value, naming the column, when runs differ."""
    values = list(dict.fromkeys(frame[column].dropna().astype(str))) if column in frame.columns else []
    values = values or [default]
    if len(values) == 1:
        return phrases.get(values[0], tex_escape(values[0]))
    return "; ".join(rf"{phrases.get(v, tex_escape(v))} (\texttt{{{tex_escape(column)}}} = "
                     rf"\texttt{{{tex_escape(v)}}})" for v in values)


def obs_scaling_sentence(frame: pd.DataFrame) -> str:
    """How observations reach the models (config obs_scaling), as a sentence."""
    raw = "Observations reach the models as the environment returns them, unscaled."
    scaled = (r"Observations are scaled by the finite bounds of the observation space to "
              r"\([-1, 1]\) before they reach a model; unbounded dimensions pass unchanged.")
    values = set(frame["obs_scaling"].dropna().astype(str)) if "obs_scaling" in frame.columns else {"none"}
    if values <= {"none"}:
        return raw
    if values == {"bounds"}:
        return scaled
    names = _join([rf"\texttt{{{tex_escape(x)}}}" for x in sorted(frame.loc[frame["obs_scaling"] == "bounds", "experiment"].unique())])
    return (rf"Observations reach the models unscaled, except in {names}, where they are scaled by "
            r"the finite bounds of the observation space to \([-1, 1]\).")


def config_phrase(frame: pd.DataFrame, column: str, kind: str) -> str:
    """A config column over all runs: its value if one, "a to b" if numbers vary, else a list.

    popsize 0 is pycma's default population, written as such.
    """
    if column not in frame.columns:
        return MISSING
    values = frame[column].dropna()
    if values.empty:
        return MISSING
    if kind == "text":
        return _join([tex_escape(v) for v in dict.fromkeys(values.astype(str))])
    x = pd.to_numeric(values, errors="coerce").dropna()
    if x.empty:
        return MISSING

    def one(v: float) -> str:
        if column == "popsize" and v == 0:
            return "pycma's default"
        if kind == "steps":
            return fmt_steps(v)
        return fmt_int(v) if kind == "int" else f"{v:g}".replace("-", r"\ensuremath{-}")

    lo, hi = float(x.min()), float(x.max())
    return one(lo) if lo == hi else f"{one(lo)} to {one(hi)}"


READINGS = {
    "support": "as the hypothesis predicts",
    "against": "contrary to what the hypothesis predicts",
    "open": "which, with this number of seeds, neither confirms nor contradicts the hypothesis",
    "none": "so the hypothesis cannot be judged on this environment",
}
"""How an env's verdicts read against the hypothesis (a tree beats the continuous baselines)."""


BASELINE_NAMES = {"linear": "the linear policy", "mlp": "the MLP"}


def _comparison(e: str, tree: str | None, keys: Mapping[str, str], m: Mapping[str, str]) -> tuple[str, str]:
    """The best tree against each baseline that ran, in words: (verdicts, IQM scores).

    Only baselines with runs on the env are named; the text holds the numbers themselves
    (already formatted from the data), so a macro that holds it can stand anywhere.
    """
    if tree is None:
        return "no tree variant ran on this environment", "no tree variant ran"
    ran = [b for b in BASELINES if keys.get(b, "none") != "none"]
    head = rf"the best tree variant, \textsf{{{tex_escape(tree)}}},"
    if not ran:
        return head + " had no continuous baseline to be compared with", f"the best tree variant reached {m[f'BestTreeIqm{e}']}"
    parts = []
    for b in ran:
        i = label_macro(b)
        parts.append(f"{m[f'TreeVs{i}Verdict{e}']} {BASELINE_NAMES[b]} (probability of improvement "
                     f"{m[f'TreeVs{i}Poi{e}']}, {m['ConfidencePct']} CI {m[f'TreeVs{i}PoiLo{e}']} "
                     f"to {m[f'TreeVs{i}PoiHi{e}']})")
    text = head + " " + _join(parts)
    scores = [f"the best tree variant reached {m[f'BestTreeIqm{e}']}"]
    scores += [f"{BASELINE_NAMES[b]} {m[f'IqmTest{e}{label_macro(b)}']}" for b in ran]
    return text, _join(scores)


def _reading(keys: Mapping[str, str]) -> str:
    """Key of READINGS from the verdicts of the best tree against each baseline."""
    found = [k for k in keys.values() if k != "none"]
    if not found:
        return "none"
    if "worse" in found:
        return "against"
    if all(k == "better" for k in found):
        return "support"
    return "open"


def _join(items: Sequence[str]) -> str:
    if len(items) <= 2:
        return " and ".join(items)
    return ", ".join(items[:-1]) + ", and " + items[-1]


def _hypothesis(readings: Sequence[str]) -> str:
    """One clause on the hypothesis over all envs, from each env's key of READINGS."""
    judged = [r for r in readings if r != "none"]
    n, support, against = len(judged), judged.count("support"), judged.count("against")
    if n == 0:
        return ("the data cannot judge the hypothesis: no environment has runs of both a tree "
                "and a continuous baseline")
    if support == n:
        return "the data support the hypothesis on every environment where it could be tested"
    if against == n:
        return "the data contradict the hypothesis on every environment where it could be tested"
    if support:
        text = f"the data support the hypothesis on {support} of the {n} environments where it could be tested"
        return text + (f", contradict it on {against}" if against else "") + " and leave it open on the rest"
    if against:
        return (f"the data do not support the hypothesis: on no environment did the best tree beat "
                f"every continuous baseline, and on {against} of {n} it lost to one")
    return ("the data neither support nor contradict the hypothesis: on no environment did the "
            "seeds separate the best tree from the continuous baselines")


def format_macros(numbers: Mapping[str, str], source: str = "results/summary.csv") -> str:
    """The macros as a LaTeX file of \\newcommand lines."""
    bad = [k for k in numbers if not re.fullmatch(r"[A-Za-z]+", k)]
    if bad:
        raise ValueError(f"macro names must be letters only: {bad}")
    lines = [f"% Generated by tree_es.paper.write_numbers from {source}; do not edit."]
    lines += [f"\\newcommand{{\\{k}}}{{{v}}}" for k, v in numbers.items()]
    return "\n".join(lines) + "\n"


def write_numbers(
    summary_csv: str | Path,
    out_tex: str | Path,
    hardware: Mapping[str, str] | None = None,
    software: Mapping[str, str] | None = None,
    reps: int = 2000,
    alpha: float = 0.05,
    seed: int = 0,
    facts: Mapping[str, EnvFacts] | None = None,
) -> dict[str, str]:
    """Write paper/generated/numbers.tex (one \\newcommand per number) and return the macros."""
    numbers = compute_numbers(pd.read_csv(summary_csv), hardware, software, facts, reps, alpha, seed)
    out = Path(out_tex)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(format_macros(numbers, Path(summary_csv).as_posix()))
    return numbers


# -- generated sections --------------------------------------------------------------------

FIGURE_CAPTIONS = {
    "curves": "Learning curves against environment steps: the best training return so far "
    "(left; the best of each generation's means over a few episodes, so optimistic) and the "
    "incumbent's mean return on the fixed validation episodes (right); median over seeds with "
    "the interquartile range shaded; the dashed line is the solve threshold.",
    "scores": "Test returns of every run, one point per seed, with their quartiles (box) and "
    "interquartile mean (diamond); the dashed line is the solve threshold.",
    "iqm": "Interquartile mean of the test returns of each model with its \\ConfidencePct{} "
    "stratified bootstrap confidence interval.",
    "poi": "Probability that a run of each tree variant scores higher than a run of each "
    "continuous baseline, with \\ConfidencePct{} bootstrap confidence intervals; at one half "
    "(dashed) neither is ahead.",
    "growth": "Size of the trees (nodes) against environment steps, median over seeds; ticks "
    "mark growths, the dotted line the node limit.",
    "tree": "The best tree found, as it acts: each internal node with its linear test, each "
    "leaf with its action, both with their visit counts.",
    "sweep": "Test return against the hyperparameter varied between experiments of one model.",
    "solved": "Fraction of runs solved, per environment and model.",
}
"""Caption per figure kind: the file name's first part, ``{kind}_{env slug}.pdf``."""


def figure_caption(stem: str, env: str | None = None) -> str:
    """Caption of a generated figure, looked up by its kind (the stem's first word)."""
    kind = stem.split("_", 1)[0].split("-", 1)[0]
    text = FIGURE_CAPTIONS.get(kind, f"{tex_escape(kind.capitalize())}.")
    return rf"\texttt{{{tex_escape(env)}}}: {text}" if env else text


def env_of(path: str | Path, slugs: Sequence[str]) -> str | None:
    """The env slug a figure or table belongs to (``{kind}_{slug}.ext``), or None if none."""
    stem = Path(path).stem
    hits = [slug for slug in slugs if stem.endswith("_" + slug)]
    return max(hits, key=len) if hits else None


def _table_lines(table: Path, base: Path) -> list[str]:
    """Input a generated table; wrap it in a float unless it is one already."""
    ref = _rel(table, base)
    text = table.read_text() if table.exists() else ""
    if r"\begin{table" in text or r"\begin{longtable" in text:
        return [rf"\input{{{ref}}}", ""]
    return [r"\begin{table}[htbp]", r"\centering\FitTabular", rf"\input{{{ref}}}", r"\end{table}", ""]


def _sentences(e: str, group: pd.DataFrame, discrete: bool) -> list[str]:
    """The prose of one env's results section, every number a macro of numbers.tex.

    The data decide which sentences are said (a threshold, solved runs, trees and baselines
    to compare); the numbers in them are always macros.
    """
    labels = labels_in_order(group["label"])
    has_threshold = not _isnan(_median(_col(group, "solve_threshold")))
    head = rf"On \EnvName{e}, \Runs{e} runs were trained with seeds \Seeds{e}, taking \RunTime{e} of run time in total"
    if has_threshold:
        head += rf"; \Solved{e} of them were solved, reaching the threshold of \SolveThreshold{e}."
    else:
        head += "; the environment defines no solve threshold, so the runs are compared by score alone."
    head += (rf" The best run, a \BestTestLabel{e} model with seed \BestTestSeed{e}, scored \BestTest{e} "
             r"on average over the held-out test episodes.")
    out = [head]
    for label in labels:
        g = group[group["label"] == label]
        el = e + label_macro(label)
        text = rf"The \textsf{{{tex_escape(label)}}} variant{_pooled(g)} "
        if has_threshold:
            text += rf"solved \SolvedFrac{el} runs (\SolvedPct{el}); its test scores have "
        else:
            text += "reached test scores with "
        text += (rf"an interquartile mean of \IqmTest{el} (\ConfidencePct CI \IqmLo{el} to \IqmHi{el}), "
                 rf"a median of \MedianTest{el} and a best of \BestTest{el}")
        if label.startswith(TREE_PREFIX) and "n_nodes" in g.columns:
            text += rf"; its final trees have a median of \MedianNodes{el} nodes"
            if "n_nodes_pruned" in g.columns:
                text += rf" (\MedianNodesPruned{el} once unvisited branches are pruned)"
            if "depth" in g.columns:
                text += rf" and a median depth of \MedianDepth{el}"
        if has_threshold and g["solved"].any() and "steps_to_solve" in g.columns:
            text += rf"; the solved runs needed a median of \MedianStepsToSolve{el} environment steps"
        out.append(text + ".")
    if any(lab.startswith(TREE_PREFIX) for lab in labels) and any(lab in BASELINES for lab in labels):
        out.append(rf"Over seeds, \Comparison{e}. \MissingBaselines{e}")
    if discrete and {"tree/linear", "tree/perceptron"} <= set(labels):
        out.append(
            r"The action space is discrete, so a perceptron leaf and a linear leaf with the same "
            r"weights pick the same action; \textsf{tree/perceptron} and \textsf{tree/linear} "
            rf"ended identical in \PerceptronSameAsLinear{e} of \PerceptronLinearPairs{e} seeds."
        )
    return out


def _pooled(group: pd.DataFrame) -> str:
    """`` (pooled over 4 experiments that vary init_depth and growth)`` when a label has several."""
    n = group["experiment"].nunique()
    if n < 2:
        return ""
    keys = [f.name for f in dataclasses.fields(TrainConfig) if f.name in group.columns and f.name != "seed"]
    first = group.groupby("experiment")[keys].first()
    varying = [k for k in keys if first[k].astype(str).nunique() > 1]
    names = [rf"\texttt{{{tex_escape(k)}}}" for k in varying]
    what = " that vary " + _join(names) if varying else ""
    return f" (pooled over {n} experiments{what})"


def write_sections(
    summary_csv: str | Path,
    out_tex: str | Path,
    figures: Sequence[str | Path] = (),
    tables: Sequence[str | Path] = (),
    base: str | Path = "paper",
    facts: Mapping[str, EnvFacts] | None = None,
    level: str = "subsection",
) -> list[str]:
    """Write paper/generated/results_sections.tex, one section per env; return the env keys.

    `figures` (PDFs) and `tables` (.tex) are the generated files; each goes to the section of
    the env whose slug ends its name (``curves_LunarLander-v3.pdf``), the rollout filmstrip
    last, and those of no env (e.g. ``hyperparameters.tex``, cross-env figures) to a closing
    section "Across environments" (tables/hyperparameters.tex is input by thesis.tex itself).
    Paths are written relative to `base`, the folder latexmk runs in.
    """
    frame = load_summary(pd.read_csv(summary_csv))
    base = Path(base)
    envs = envs_in_order(frame)
    slugs = list(dict.fromkeys(frame["slug"]))
    figures = [Path(f) for f in figures if Path(f).suffix == ".pdf"]
    tables = [Path(t) for t in tables if Path(t).stem != "hyperparameters"]
    lines = [f"% Generated by tree_es.paper.write_sections from {Path(summary_csv).as_posix()}; do not edit."]
    for env in envs:
        group = frame[frame["env_key"] == env]
        e, slug = group["env_id"].iloc[0], group["slug"].iloc[0]
        f = (facts or {}).get(env) or env_facts(group["env"].iloc[0], group["env_kwargs"].iloc[0])
        lines += ["", rf"\{level}{{\texttt{{{tex_escape(env)}}}}}\label{{sec:results-{e}}}", ""]
        lines += [_brace_macros(t) + "\n" for t in _sentences(e, group, f.action == "discrete")]
        for table in (t for t in tables if env_of(t, slugs) == slug):
            lines += _table_lines(table, base)
        mine = [p for p in figures if env_of(p, slugs) == slug]
        for fig in sorted(mine, key=lambda p: (p.stem.startswith("rollout"), p.name)):
            if fig.stem.startswith("rollout"):
                caption = (rf"\texttt{{{tex_escape(env)}}}: the first test episode of the best run "
                           rf"(\BestTestLabel{e}, seed \BestTestSeed{e}), frames evenly spaced in time.")
            else:
                caption = figure_caption(fig.stem, env)
            lines += _figure(fig, base, caption, f"fig:{letters(fig.stem)}")
        lines.append(r"\clearpage")
    rest_tables = [t for t in tables if env_of(t, slugs) is None]
    rest_figures = [p for p in figures if env_of(p, slugs) is None]
    if rest_tables or rest_figures:
        lines += ["", rf"\{level}{{Across environments}}\label{{sec:results-all}}", ""]
        for table in rest_tables:
            lines += _table_lines(table, base)
        for fig in rest_figures:
            lines += _figure(fig, base, figure_caption(fig.stem), f"fig:{letters(fig.stem)}")
    out = Path(out_tex)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines) + "\n")
    return envs


def _brace_macros(text: str) -> str:
    r"""``\Name`` followed by a space becomes ``\Name{}``, so TeX keeps the space."""
    return re.sub(r"(\\[A-Za-z]+)(?= )", r"\1{}", text)


def _rel(path: Path, base: Path) -> str:
    return Path(os.path.relpath(path, base)).as_posix()


def _figure(path: Path, base: Path, caption: str, label: str) -> list[str]:
    return [r"\begin{figure}[htbp]", r"\centering",
            rf"\includegraphics[width=\linewidth,height=0.3\textheight,keepaspectratio]{{{_rel(path, base)}}}",
            rf"\caption{{{caption}}}", rf"\label{{{label}}}", r"\end{figure}", ""]


def write_setup(summary_csv: str | Path, out_tex: str | Path, facts: Mapping[str, EnvFacts] | None = None) -> None:
    """Write paper/generated/setup_envs.tex: an itemised list of the environments run."""
    frame = load_summary(pd.read_csv(summary_csv))
    lines = [f"% Generated by tree_es.paper.write_setup from {Path(summary_csv).as_posix()}; do not edit.",
             r"\begin{itemize}"]
    for env in envs_in_order(frame):
        group = frame[frame["env_key"] == env]
        e = group["env_id"].iloc[0]
        f = (facts or {}).get(env) or env_facts(group["env"].iloc[0], group["env_kwargs"].iloc[0])
        if f.action == "discrete":
            space = rf"\NumObs{e} observations and \NumActions{e} discrete actions"
        elif f.action == "continuous":
            dims = "dimension" if f.n_act == 1 else "dimensions"
            space = rf"\NumObs{e} observations and \NumActions{e} continuous action {dims}"
        else:
            space = "spaces as registered in Gymnasium"
        labels = ", ".join(rf"\textsf{{{tex_escape(lab)}}}" for lab in labels_in_order(group["label"]))
        if _isnan(_median(_col(group, "solve_threshold"))):
            solved = "no solve threshold"
        else:
            solved = rf"solved at a test score of \SolveThreshold{e}"
        lines.append(_brace_macros(
            rf"\item \EnvName{e}: {space}; {solved}; a budget of \Budget{e} environment steps "
            rf"per run; models {labels}; seeds \Seeds{e}."
        ))
    lines.append(r"\end{itemize}")
    out = Path(out_tex)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines) + "\n")


# -- the PDF -------------------------------------------------------------------------------

LATEX_PACKAGES = ("latexmk", "texlive-latex-recommended")
"""Debian packages that provide latexmk, pdflatex and every LaTeX package thesis.tex uses."""


class LatexMissing(RuntimeError):
    """latexmk or pdflatex is not installed; the message says how to install them."""


class LatexError(RuntimeError):
    """The document did not compile; the message holds LaTeX's error lines."""


def latex_missing() -> list[str]:
    """The LaTeX programs the build needs that are not on PATH."""
    return [tool for tool in ("latexmk", "pdflatex") if shutil.which(tool) is None]


def build_pdf(tex: str | Path, out_pdf: str | Path | None = None, log: str | Path | None = None) -> Path:
    """Run latexmk -pdf on `tex` in its own folder (aux files in build/); return the PDF.

    Raises LatexMissing naming the Debian packages when LaTeX is absent, and LatexError
    with LaTeX's error lines (all of latexmk's output in `log`) when it does not compile.
    """
    missing = latex_missing()
    if missing:
        raise LatexMissing(
            f"{' and '.join(missing)} not found; install LaTeX with: "
            f"apt-get install -y --no-install-recommends {' '.join(LATEX_PACKAGES)}"
        )
    tex = Path(tex).resolve()
    cmd = ["latexmk", "-pdf", "-interaction=nonstopmode", "-halt-on-error", "-file-line-error",
           "-outdir=build", tex.name]
    result = subprocess.run(cmd, cwd=tex.parent, capture_output=True, text=True)
    if log is not None:
        Path(log).parent.mkdir(parents=True, exist_ok=True)
        Path(log).write_text(f"$ (cd {tex.parent} && {' '.join(cmd)})\n{result.stdout}{result.stderr}")
    if result.returncode != 0:
        errors = [line for line in result.stdout.splitlines() if ".tex:" in line or line.startswith("!")]
        raise LatexError(
            f"latexmk failed on {tex} (exit {result.returncode}); full output in {log or 'stdout'}:\n"
            + ("\n".join(errors[-10:]) or result.stdout[-2000:])
        )
    built = tex.parent / "build" / tex.with_suffix(".pdf").name
    out = Path(out_pdf) if out_pdf is not None else tex.with_suffix(".pdf")
    out.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(built, out)
    return out
