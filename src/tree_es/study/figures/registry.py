"""The figure registry of the results chapter (thesis ch. 3): one entry per figure kind.

Each `FigureKind` names its draw function (one signature: `FigureData`, env slug or None,
`FigureOptions` -> Figure), whether it is drawn per environment or once over all, which
environments it applies to, whether it reads curves.csv, and its captions: LaTeX for the
chapter, reST for the Snakemake report. The figure rules (workflow/rules/figures.smk), the
target lists (workflow/rules/common.smk), the report captions and the chapter's captions
(tree_es.study.paper.sections) are all derived from `FIGURES`. Adding a figure kind is one
entry here plus its draw function.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from .. import style
from .across import across_envs
from .common import FigureData, FigureOptions, save
from .curves import growth_variants, learning_curves, learning_curves_wall, tree_growth
from .scores import improvement, iqm_ci, score_boxes, sweep
from .tree import best_tree

Needs = Literal["runs", "trees", "trees+baselines", "sweep", "growth"]


@dataclass(frozen=True)
class EnvRuns:
    """What an environment's experiments hold, which decides the figures it gets."""

    trees: bool  # some experiment trains a tree model
    baselines: bool  # some experiment trains a linear or mlp model
    sweep: bool  # several experiments share a model label
    growth: bool = False  # some experiment is a growth variant (role growth)


@dataclass(frozen=True)
class FigureKind:
    """One kind of figure: `{name}_{slug}.pdf|png` per env, or `{name}.pdf|png` once."""

    name: str
    draw: Callable[[FigureData, str | None, FigureOptions], Any]
    caption: str  # LaTeX, may use numbers.tex macros
    report: str  # reST for the Snakemake report; {env} is the environment's name
    per_env: bool = True
    needs: Needs = "runs"
    curves: bool = False  # reads results/curves.csv
    anchors: bool = False  # reads results/random_policy.csv (tree_es.study.anchors)

    def applies(self, env: EnvRuns) -> bool:
        """Whether an environment with these runs gets this figure."""
        return {
            "runs": True,
            "trees": env.trees,
            "trees+baselines": env.trees and env.baselines,
            "sweep": env.sweep,
            "growth": env.growth,
        }[self.needs]

    def stem(self, slug: str | None) -> str:
        """The file name without extension."""
        return f"{self.name}_{slug}" if self.per_env else self.name


_STOPPED = (
    "A run that stopped before the longest one (solved, or out of budget) is carried forward flat at its last value."
)
_STEPS = (
    "Environment steps count training and validation: each run's validation steps (its recorded total) are "
    "placed on the generations that validated, in proportion to the candidates each scored, which is exact "
    "where every validation episode has the same length."
)
_WALL = (
    "Wall-clock time is each run's own, as its log records it at the end of every generation (training and "
    "validation, summed over resumptions), on the machine and with the workers it ran with."
)

CONVENTIONS = (
    r"In the figures, a line over seeds is their interquartile mean (IQM) with its \ConfidencePct{} "
    r"bootstrap band, and the dashed line is the solve threshold; a threshold far outside the data is "
    r"named in the corner of the axes instead. " + _STOPPED + " " + _STEPS + " " + _WALL
)
"""What every figure of the chapter shares, said once before the results (tree_es.study.paper.sections),
so the captions stay short."""

FIGURES: dict[str, FigureKind] = {
    k.name: k
    for k in (
        FigureKind(
            "curves",
            learning_curves,
            curves=True,
            caption=r"Learning curves against environment steps: the best training return so far (left) and the "
            r"incumbent's validation return (right).",
            report="Learning curves on {env} against environment steps, training plus validation. Left: the "
            "best training return found so far (the best of each generation's means over a few training "
            "episodes, so it runs ahead of what the policy returns). Right: the incumbent's mean return on "
            "the fixed validation episodes. Each run is carried forward on a common grid of environment "
            "steps; the line is the interquartile mean (IQM) over seeds, the band its percentile bootstrap "
            "confidence interval, the dashed line the solve threshold. " + _STOPPED + " " + _STEPS + " Missing "
            "runs, if any, are named under the figure.",
        ),
        FigureKind(
            "curves_wall",
            learning_curves_wall,
            curves=True,
            caption="Learning curves against wall-clock time, as against environment steps.",
            report="Learning curves on {env} against wall-clock time. Left: the best training return found so "
            "far; right: the incumbent's mean return on the fixed validation episodes. Each run is carried "
            "forward on a common grid of seconds; the line is the interquartile mean (IQM) over seeds, the "
            "band its percentile bootstrap confidence interval, the dashed line the solve threshold. "
            + _STOPPED
            + " "
            + _WALL
            + " Missing runs, if any, are named under the figure.",
        ),
        FigureKind(
            "scores",
            score_boxes,
            caption="Test return of every run (points), their interquartile mean (diamond) and, over five or more "
            "runs, their quartiles (box).",
            report="Final test scores on {env}: each point is one seed's mean return over its held-out test "
            "episodes, the box their quartiles, the black diamond their interquartile mean; the dashed line "
            "is the solve threshold. Missing runs, if any, are named under the figure.",
        ),
        FigureKind(
            "iqm",
            iqm_ci,
            caption=r"Interquartile mean of the test returns per model, with its \ConfidencePct{} stratified bootstrap "
            "interval.",
            report="Interquartile mean (IQM) of the test score per model on {env}, with a stratified "
            'bootstrap confidence interval (Agarwal et al., 2021, "Deep Reinforcement Learning at the Edge '
            'of the Statistical Precipice"); n is the number of seeds; the dashed line is the solve threshold.',
        ),
        FigureKind(
            "growth",
            tree_growth,
            needs="trees",
            curves=True,
            caption="Tree size against environment steps: each run thin, ticked where it grew, the median bold; "
            "dotted, the node limit.",
            report="Tree size on {env}: nodes of the current tree against environment steps (training plus "
            "validation), each run a thin "
            "line with a tick where the tree grew (thesis Algorithm 3, on stagnation), the bold line the "
            "median over seeds; the dotted line is the node limit. " + _STOPPED,
        ),
        FigureKind(
            "growthrules",
            growth_variants,
            needs="growth",
            curves=True,
            caption="The growth comparison: tree size against environment steps per growth rule, drawn as the tree "
            "sizes are.",
            report="Growth comparison on {env}: nodes of the current tree against environment steps (training "
            "plus validation) for each "
            "growth variant of the table (rows with role growth: the thesis's rule, fixed depth, warm "
            "restarts, ...) and the main tree row of the same model, at the same budget. Thin lines are "
            "runs, ticks their growths, bold lines the median over seeds; the dotted line is the node limit. "
            + _STOPPED,
        ),
        FigureKind(
            "tree",
            best_tree,
            needs="trees",
            caption="The best tree found, with its visit counts on the test episodes; where its rules are too long to "
            "print legibly, its nodes are numbered as in its rules table.",
            report="The best tree on {env} (highest test score among the tree runs; ties: the experiment "
            "first in the table, then the lowest seed). Boxes are splits, written in full as the linear "
            'function of the observation features that sends an input left ("yes") when it is positive; '
            "rounded boxes are leaves with the action they take. Visit counts are over the test episodes; "
            "never-visited nodes are pruned before drawing.",
        ),
        FigureKind(
            "poi",
            improvement,
            needs="trees+baselines",
            caption=r"Probability that a run of each tree variant scores above a run of each baseline, with "
            r"\ConfidencePct{} bootstrap intervals; dashed, one half.",
            report="Probability of improvement on {env}: the probability that a run of a tree variant scores "
            "higher on the test episodes than a run of a continuous baseline, with a bootstrap confidence "
            "interval (Agarwal et al., 2021). An interval above 0.5 (dashed) means the tree is better more "
            "often than not.",
        ),
        FigureKind(
            "sweep",
            sweep,
            needs="sweep",
            caption="Test return against the hyperparameter varied between experiments of one model.",
            report="Hyperparameter sweep on {env}: the test score of every run against each configuration "
            "column that differs between the experiments of the table; lines join the medians. Drawn only "
            "when several experiments of an environment share a model label.",
        ),
        FigureKind(
            "across",
            across_envs,
            per_env=False,
            anchors=True,
            caption=r"Environments pooled on fixed anchors (0 a uniformly random policy, 1 the solve threshold), "
            r"sanity checks left out: the interquartile mean per model with its \ConfidencePct{} stratified "
            r"bootstrap interval (left) and performance profiles with pointwise bands (right).",
            report="All environments pooled: each run's test score normalized on its environment's scale (0 the "
            "worst run there, 1 the solve threshold, or the best run where there is none). Left: the "
            "interquartile mean per model with its stratified bootstrap confidence interval; right: the "
            "performance profile (fraction of runs above each normalized score, every environment weighing "
            "the same) with pointwise bootstrap bands (Agarwal et al., 2021).",
        ),
    )
}
"""Figure kind -> its entry, in the order the chapter shows them."""


def figure_stems(envs: Mapping[str, EnvRuns]) -> list[str]:
    """Every figure (file name without extension) that environments with these runs call for."""
    stems = [k.stem(slug) for slug, env in envs.items() for k in FIGURES.values() if k.per_env and k.applies(env)]
    return stems + [k.stem(None) for k in FIGURES.values() if not k.per_env]


def kind_of(stem: str) -> FigureKind | None:
    """The registered kind of a figure file's stem (`curves_CartPole-v1` -> curves)."""
    hits = [k for k in FIGURES.values() if stem == k.name or stem.startswith(k.name + "_")]
    return max(hits, key=lambda k: len(k.name)) if hits else None


def draw(kind: str, data: FigureData, slug: str | None = None, options: FigureOptions | None = None):
    """The Figure of one kind, drawn with the shared style."""
    if kind not in FIGURES:
        raise ValueError(f"unknown figure kind {kind!r}; known: {', '.join(FIGURES)}")
    with style.use():
        return FIGURES[kind].draw(data, slug, options or FigureOptions())


def make_figure(
    kind: str,
    summary_csv: str | Path,
    curves_csv: str | Path | None,
    missing_csv: str | Path | None,
    outputs: Sequence[str | Path],
    slug: str | None = None,
    options: Mapping[str, Any] | None = None,
    anchors_csv: str | Path | None = None,
) -> None:
    """Draw one figure kind (for one env `slug`, or over all) from results/ files and save it."""
    opts = FigureOptions.from_mapping(dict(options or {}))
    write(kind, FigureData.read(summary_csv, missing_csv, curves_csv, anchors_csv), slug, opts, outputs)


def write(kind: str, data: FigureData, slug: str | None, options: FigureOptions, outputs: Sequence[str | Path]) -> None:
    """Draw one figure kind and save it to each output (PDF, PNG, ...), with the shared style."""
    fig = draw(kind, data, slug, options)
    with style.use():
        save(fig, outputs, dpi=options.dpi)


def env_runs(experiments: Iterable[Any]) -> dict[str, EnvRuns]:
    """Slug -> EnvRuns of an experiments table (tree_es.experiments.Experiment rows); only
    role model rows decide trees, baselines and sweep, growth rows only `growth`."""
    from collections import Counter

    experiments = list(experiments)
    main = [e for e in experiments if getattr(e, "role", "model") == "model"]
    counts = Counter((e.slug, e.label) for e in main)
    out = {}
    for slug in dict.fromkeys(e.slug for e in experiments):
        models = {e.config.model for e in main if e.slug == slug}
        grows = any(getattr(e, "role", "model") == "growth" for e in experiments if e.slug == slug)
        out[slug] = EnvRuns(
            trees="tree" in models,
            baselines=bool(models - {"tree"}),
            sweep=any(n > 1 for (s, _), n in counts.items() if s == slug),
            growth=grows,
        )
    return out
