"""Statistics across seeds, after rliable (Agarwal et al. 2021).

Agarwal, Schwarzer, Castro, Courville, Bellemare, "Deep Reinforcement Learning at the Edge
of the Statistical Precipice", NeurIPS 2021. The thesis compares tree policies with the
continuous baselines by the paper's tools, re-implemented here with numpy and scipy only:
stratified bootstrap confidence intervals (sec. 4.1), performance profiles (sec. 4.2), and
the interquartile mean and probability of improvement (sec. 4.3).

Scores are given for one task as a 1-D array of runs, or for several tasks as a mapping
task -> 1-D array (tasks may have different numbers of runs) or a 2-D array of shape
(runs, tasks) as in rliable. NaN scores are dropped everywhere before anything is computed;
a task with no score left is dropped. With no score at all a result is NaN; with one run
per task every bootstrap sample equals the data, so a CI collapses to the point estimate.
All randomness comes from ``np.random.default_rng(seed)``; tasks are resampled in sorted
order of their names, so the same seed gives the same interval.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike
from scipy.stats import trim_mean

Scores = Mapping[str, ArrayLike] | ArrayLike
"""Runs of one task (1-D), or of several tasks (mapping task -> 1-D, or 2-D runs x tasks)."""

Seed = int | np.random.Generator

CONTINUOUS = ("linear", "mlp")
"""Labels of the continuous baselines."""

SUMMARY_COLUMNS = ("n", "mean", "median", "iqm", "iqm_lo", "iqm_hi")
IMPROVEMENT_COLUMNS = ("env", "label_x", "label_y", "n_x", "n_y", "poi", "poi_lo", "poi_hi")
PROFILE_COLUMNS = ("label", "tau", "fraction", "lo", "hi")


# -- scores in, scores checked -------------------------------------------------------------


def _finite(x: ArrayLike) -> np.ndarray:
    """Flatten to float and drop NaN."""
    x = np.asarray(x, dtype=float).ravel()
    return x[~np.isnan(x)]


def _tasks(scores: Scores) -> dict[str, np.ndarray]:
    """Scores as task -> 1-D runs without NaN, empty tasks dropped, in sorted task order."""
    if isinstance(scores, Mapping):
        tasks = {str(k): _finite(v) for k, v in scores.items()}
    else:
        a = np.asarray(scores, dtype=float)
        if a.ndim > 2:
            raise ValueError(f"scores must be 1-D (runs) or 2-D (runs, tasks), got shape {a.shape}")
        a = a.reshape(-1, 1) if a.ndim < 2 else a
        tasks = {str(j): _finite(a[:, j]) for j in range(a.shape[1])}
    return {k: tasks[k] for k in sorted(tasks) if tasks[k].size}


def _paired_tasks(x: Scores, y: Scores) -> list[tuple[np.ndarray, np.ndarray]]:
    """The tasks of x and y side by side; a task with no score on either side is dropped."""
    if isinstance(x, Mapping) != isinstance(y, Mapping):
        raise ValueError("x and y must both be mappings task -> scores, or both arrays")
    keys_x = {str(k) for k in x} if isinstance(x, Mapping) else None
    keys_y = {str(k) for k in y} if isinstance(y, Mapping) else None
    if keys_x != keys_y:
        raise ValueError(f"x and y must have the same tasks; differ in {sorted((keys_x or set()) ^ (keys_y or set()))}")
    tx, ty = _tasks(x), _tasks(y)
    return [(tx[k], ty[k]) for k in sorted(tx.keys() & ty.keys())]


def _check(reps: int, alpha: float) -> None:
    if not isinstance(reps, (int, np.integer)) or reps < 1:
        raise ValueError(f"reps must be a positive integer, got {reps!r}")
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"alpha must be in (0, 1), got {alpha!r}")


def _resample(n: int, reps: int, rng: np.random.Generator) -> np.ndarray:
    """Bootstrap indices, shape (reps, n): n runs drawn with replacement, reps times."""
    return rng.integers(0, n, size=(reps, n))


def _counts(n: int, reps: int, rng: np.random.Generator) -> np.ndarray:
    """How often each run is drawn in each bootstrap sample, shape (reps, n)."""
    idx = _resample(n, reps, rng) + n * np.arange(reps)[:, None]
    return np.bincount(idx.ravel(), minlength=reps * n).reshape(reps, n).astype(float)


def _interval(values: np.ndarray, alpha: float) -> tuple[np.ndarray, np.ndarray]:
    """Percentile interval of a bootstrap distribution along axis 0."""
    lo, hi = np.percentile(values, [100 * alpha / 2, 100 * (1 - alpha / 2)], axis=0)
    return lo, hi


# -- aggregate metrics ---------------------------------------------------------------------


def iqm(x: ArrayLike) -> float:
    """Interquartile mean (sec. 4.3): ``scipy.stats.trim_mean(x, 0.25)`` of the flattened scores.

    This is exactly rliable's ``aggregate_iqm``: trim_mean cuts ``int(0.25 * n)`` whole
    scores from each end (no fractional weighting), so for n = 6 it is the mean of the
    middle four. NaN scores are dropped first; with none left the result is NaN.
    """
    x = _finite(x)
    return float(trim_mean(x, 0.25)) if x.size else float("nan")


def stratified_bootstrap_ci(
    scores: Scores,
    statistic: Callable[[np.ndarray], float] = iqm,
    reps: int = 2000,
    alpha: float = 0.05,
    seed: Seed = 0,
) -> tuple[float, float, float]:
    """Point estimate and percentile (1 - alpha) CI by stratified bootstrap (sec. 4.1).

    Each bootstrap sample redraws the runs of every task with replacement, independently
    per task (the task set is fixed), and applies ``statistic`` to the concatenation of all
    tasks' runs, as rliable's ``StratifiedBootstrap`` without task resampling. For one task
    this is the usual bootstrap. The percentile interval need not contain the point
    estimate for a skewed bootstrap distribution, though it does in ordinary cases.
    """
    _check(reps, alpha)
    tasks = _tasks(scores)
    if not tasks:
        return float("nan"), float("nan"), float("nan")
    point = float(statistic(np.concatenate(list(tasks.values()))))
    rng = np.random.default_rng(seed)
    boot = np.concatenate([x[_resample(x.size, reps, rng)] for x in tasks.values()], axis=1)
    if statistic is iqm:
        # trim_mean along rows equals the loop below and is two orders of magnitude faster.
        values = trim_mean(boot, 0.25, axis=1)
    else:
        values = np.array([statistic(row) for row in boot], dtype=float)
    lo, hi = _interval(values, alpha)
    return point, float(lo), float(hi)


def _poi_kernel(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """1 where x_i > y_j, 0.5 where tied, 0 otherwise; shape (n, m)."""
    return (x[:, None] > y[None, :]) + 0.5 * (x[:, None] == y[None, :])


def probability_of_improvement(x: Scores, y: Scores) -> float:
    """P(X > Y) + 0.5 P(X = Y) over all pairs of runs, i.e. Mann-Whitney U / (n m) (sec. 4.3).

    For several tasks (mappings with the same keys) it is the mean over tasks of the
    per-task value, as in the paper. NaN scores are dropped; a task with no score on
    either side is left out; with no task left the result is NaN.
    """
    pairs = _paired_tasks(x, y)
    if not pairs:
        return float("nan")
    return float(np.mean([_poi_kernel(a, b).mean() for a, b in pairs]))


def probability_of_improvement_ci(
    x: Scores, y: Scores, reps: int = 2000, alpha: float = 0.05, seed: Seed = 0
) -> tuple[float, float, float]:
    """Probability of improvement and its percentile CI, resampling x and y independently.

    Within each task the runs of x and of y are redrawn with replacement, separately (the
    two are independent samples), as rliable does for this metric.
    """
    _check(reps, alpha)
    pairs = _paired_tasks(x, y)
    if not pairs:
        return float("nan"), float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    values = np.zeros(reps)
    for a, b in pairs:
        kernel = _poi_kernel(a, b)
        # Weighting the kernel by how often each run was drawn is the resampled U / (n m).
        cx, cy = _counts(a.size, reps, rng), _counts(b.size, reps, rng)
        values += ((cx @ kernel) * cy).sum(axis=1) / (a.size * b.size)
    values /= len(pairs)
    lo, hi = _interval(values, alpha)
    return probability_of_improvement(x, y), float(lo), float(hi)


# -- performance profiles ------------------------------------------------------------------


def _taus(taus: ArrayLike) -> np.ndarray:
    return np.atleast_1d(np.asarray(taus, dtype=float)).ravel()


def performance_profile(scores: Scores, taus: ArrayLike) -> np.ndarray:
    """Fraction of runs with score > tau, for each tau (sec. 4.2, rliable's run-score profile).

    For several tasks it is the mean over tasks of each task's fraction, so every task
    weighs the same whatever its number of runs. NaN scores are dropped; with no score
    the profile is NaN.
    """
    taus = _taus(taus)
    tasks = _tasks(scores)
    if not tasks:
        return np.full(taus.shape, np.nan)
    return np.mean([(x[:, None] > taus[None, :]).mean(axis=0) for x in tasks.values()], axis=0)


def performance_profile_ci(
    scores: Scores, taus: ArrayLike, reps: int = 2000, alpha: float = 0.05, seed: Seed = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Performance profile with pointwise percentile bands by stratified bootstrap.

    Returns ``(profile, lo, hi)``, each with one value per tau. The bands are pointwise
    (each tau on its own), as in the paper's figures.
    """
    _check(reps, alpha)
    taus = _taus(taus)
    tasks = _tasks(scores)
    if not tasks:
        nan = np.full(taus.shape, np.nan)
        return nan, nan.copy(), nan.copy()
    rng = np.random.default_rng(seed)
    values = np.zeros((reps, taus.size))
    for x in tasks.values():
        above = (x[:, None] > taus[None, :]).astype(float)
        values += _counts(x.size, reps, rng) @ above / x.size
    values /= len(tasks)
    lo, hi = _interval(values, alpha)
    return performance_profile(scores, taus), lo, hi


def normalize(scores: ArrayLike, low: ArrayLike, high: ArrayLike) -> np.ndarray:
    """Put scores on one scale: (scores - low) / (high - low), so low -> 0 and high -> 1.

    Used to pool environments, e.g. low = a random policy's mean return and high = the
    env's solve threshold, so 0 is random and 1 is solved. ``low`` and ``high`` broadcast,
    so per-row bounds work: ``normalize(df.test_mean, df.env.map(low), df.env.map(high))``.
    NaN scores stay NaN. Raises ValueError where high == low.
    """
    scores, low, high = (np.asarray(a, dtype=float) for a in (scores, low, high))
    width = high - low
    if np.any(width == 0):
        raise ValueError("normalize: high must differ from low")
    return (scores - low) / width


# -- tables over a summary DataFrame (one row per run) -------------------------------------


def _require(frame: pd.DataFrame, columns: Sequence[str]) -> None:
    missing = [c for c in columns if c not in frame.columns]
    if missing:
        raise KeyError(f"summary has no column(s) {missing}; it has {list(frame.columns)}")


def summarize(
    summary: pd.DataFrame,
    score: str = "test_mean",
    by: str | Sequence[str] = ("env", "label"),
    reps: int = 2000,
    alpha: float = 0.05,
    seed: int = 0,
) -> pd.DataFrame:
    """One row per group of ``by``: n, mean, median, iqm and its bootstrap CI over runs (seeds).

    NaN scores are dropped and not counted in n; a group with n = 0 has NaN statistics.
    Every group is bootstrapped with the same seed, so a group's interval does not depend
    on which other groups are present.
    """
    by = [by] if isinstance(by, str) else list(by)
    _require(summary, [*by, score])
    rows = []
    for key, group in summary.groupby(by, sort=True):
        x = _finite(group[score])
        point, lo, hi = stratified_bootstrap_ci(x, iqm, reps, alpha, seed)
        mean, median = (float(np.mean(x)), float(np.median(x))) if x.size else (np.nan, np.nan)
        rows.append((*key, x.size, mean, median, point, lo, hi))
    out = pd.DataFrame(rows, columns=[*by, *SUMMARY_COLUMNS])
    return out.astype({"n": int})


def _in_family(label: str, reference: str) -> bool:
    return label == reference or label.startswith(reference + "/")


def improvement_table(
    summary: pd.DataFrame,
    reference: str = "tree",
    score: str = "test_mean",
    baselines: Sequence[str] = CONTINUOUS,
    reps: int = 2000,
    alpha: float = 0.05,
    seed: int = 0,
) -> pd.DataFrame:
    """Probability that each ``reference/*`` label beats each baseline label, per env, with CI.

    Rows (env, label_x, label_y, n_x, n_y, poi, poi_lo, poi_hi) compare label_x (a label
    starting with ``reference + "/"``) with label_y (one of ``baselines``) on the runs of
    one env only. NaN scores are dropped; a pair with no run on either side is skipped.
    Every pair is bootstrapped with the same seed, so the table is deterministic.
    """
    _require(summary, ["env", "label", score])
    rows = []
    for env, group in summary.groupby("env", sort=True):
        by_label = {str(k): _finite(g[score]) for k, g in group.groupby("label", sort=True)}
        xs = [label for label in by_label if _in_family(label, reference)]
        ys = [label for label in baselines if label in by_label]
        for lx in xs:
            for ly in ys:
                x, y = by_label[lx], by_label[ly]
                if not (x.size and y.size):
                    continue
                poi, lo, hi = probability_of_improvement_ci(x, y, reps, alpha, seed)
                rows.append((env, lx, ly, x.size, y.size, poi, lo, hi))
    return pd.DataFrame(rows, columns=list(IMPROVEMENT_COLUMNS))


def normalized_scores(
    summary: pd.DataFrame,
    anchors: Mapping[str, float],
    score: str = "test_mean",
    env: str = "env",
    threshold: str = "solve_threshold",
) -> pd.Series:
    """Each run's score on its env's fixed scale (``normalize``): 0 the random policy's mean
    return (``anchors[env]``, tree_es.study.anchors), 1 the env's solve threshold. The anchors
    do not depend on the runs, so a better run always scores higher. Runs of an env with no
    anchor, no threshold, or a threshold at or below the random policy are NaN."""
    _require(summary, [env, score])
    out = pd.Series(np.nan, index=summary.index, dtype=float)
    for key, group in summary.groupby(env, sort=False):
        x = pd.to_numeric(group[score], errors="coerce")
        high = pd.to_numeric(group.get(threshold, pd.Series(dtype=float)), errors="coerce").dropna()
        low = anchors.get(str(key), np.nan)
        top = float(high.iloc[0]) if len(high) else np.nan
        if np.isfinite(low) and np.isfinite(top) and top > low:
            out[group.index] = normalize(x.to_numpy(float), low, top)
    return out


def aggregate_set(
    summary: pd.DataFrame, anchors: Mapping[str, float], env: str = "env", exclude: Sequence[str] = ()
) -> tuple[pd.DataFrame, list[str], list[str]]:
    """The runs the aggregate pools: one set of environments for every model.

    Environments: those with an anchor and a threshold above it, less `exclude` (the sanity
    checks). Models: the labels with runs on every one of them; the others are left out, so
    no model's aggregate mixes other environments than another's. Returns (runs, envs, labels
    left out)."""
    frame = summary[~summary[env].astype(str).isin(set(exclude))]
    scale = normalized_scores(frame, anchors, env=env)
    envs = list(dict.fromkeys(frame.loc[scale.notna(), env].astype(str)))
    per_label = frame.groupby("label", sort=False)[env].apply(lambda x: set(x.astype(str)))
    keep = [str(k) for k, v in per_label.items() if envs and set(envs) <= v]
    dropped = [str(k) for k in per_label.index if str(k) not in keep]
    frame = frame[frame[env].astype(str).isin(envs) & frame["label"].astype(str).isin(keep)]
    return frame, envs, dropped


AGGREGATE_COLUMNS = ("label", "n_envs", "n", "iqm", "iqm_lo", "iqm_hi")


def _by_label(summary: pd.DataFrame, anchors: Mapping[str, float], env: str) -> dict[str, dict[str, np.ndarray]]:
    """label -> env -> normalized scores (NaN dropped, empty envs left out)."""
    frame = summary.assign(_norm=normalized_scores(summary, anchors, env=env))
    return {
        str(label): {str(k): _finite(g["_norm"]) for k, g in group.groupby(env, sort=True) if _finite(g["_norm"]).size}
        for label, group in frame.groupby("label", sort=False)
    }


def aggregate_table(
    summary: pd.DataFrame,
    anchors: Mapping[str, float],
    env: str = "env",
    reps: int = 2000,
    alpha: float = 0.05,
    seed: int = 0,
    exclude: Sequence[str] = (),
) -> pd.DataFrame:
    """Per label across environments (`aggregate_set`): envs, runs, and the IQM of normalized
    scores with a stratified bootstrap CI (each env's runs resampled within the env; sec. 4.1 and 4.3)."""
    frame, _, _ = aggregate_set(summary, anchors, env, exclude)
    rows = []
    for label, tasks in _by_label(frame, anchors, env).items():
        point, lo, hi = stratified_bootstrap_ci(tasks, iqm, reps, alpha, seed) if tasks else (np.nan,) * 3
        rows.append((label, len(tasks), sum(x.size for x in tasks.values()), point, lo, hi))
    return pd.DataFrame(rows, columns=list(AGGREGATE_COLUMNS))


def aggregate_profiles(
    summary: pd.DataFrame,
    anchors: Mapping[str, float],
    taus: ArrayLike,
    env: str = "env",
    reps: int = 2000,
    alpha: float = 0.05,
    seed: int = 0,
    exclude: Sequence[str] = (),
) -> pd.DataFrame:
    """Per label (`aggregate_set`): the performance profile of normalized scores across environments
    (each env weighs the same, sec. 4.2) with pointwise bootstrap bands; columns label, tau, fraction, lo, hi."""
    t = _taus(taus)
    frame, _, _ = aggregate_set(summary, anchors, env, exclude)
    frames = []
    for label, tasks in _by_label(frame, anchors, env).items():
        fraction, lo, hi = performance_profile_ci(tasks, t, reps, alpha, seed)
        frames.append(pd.DataFrame({"label": label, "tau": t, "fraction": fraction, "lo": lo, "hi": hi}))
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(columns=list(PROFILE_COLUMNS))
