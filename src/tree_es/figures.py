"""Figures of the results chapter (thesis ch. 3), drawn from results/summary.csv and curves.csv.

One function per figure kind, each returning a matplotlib Figure for one environment
(`slug`, see tree_es.experiments.env_slug) or for all of them:

- `learning_curves`: best-so-far training return and the incumbent's validation return
  against env steps, median over seeds with the interquartile range, each run carried
  forward on a common env-step grid;
- `score_boxes`: final test score of every run over a box per model label, with the IQM;
- `solved_fraction`: fraction of seeds solved per environment and label;
- `tree_growth`: tree size against env steps, with a tick where the tree grew (2.3.3);
- `best_tree`: the best tree of an environment drawn as a diagram (splits and leaves);
- `iqm_ci` and `improvement`: the interquartile mean with its bootstrap CI and the
  probability of improvement of tree variants over the baselines (tree_es.stats);
- `sweep`: final score against each hyperparameter that varies between experiments.

Runs the table expects but results/ lacks are named in a note under each figure.
`make_figure` is the one entry point of the pipeline's figure rules.
"""

from __future__ import annotations

import dataclasses
import math
import textwrap
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from . import style
from .aggregate import group_column, groups_in_order, read_missing
from .config import TrainConfig

CONFIG_COLUMNS = tuple(
    f.name for f in dataclasses.fields(TrainConfig)
    if f.name not in ("env", "env_kwargs", "seed", "solve_threshold", "checkpoint_every")
)
"""Config columns of summary.csv that a sweep can vary (see `sweep`)."""


# ---- data helpers (pure, tested with exact values) ------------------------------------------
def carry_forward(x: np.ndarray, y: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """A run's value at each grid point: the last y recorded at x <= grid (NaN before x[0])."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    order = np.argsort(x, kind="stable")
    x, y = x[order], y[order]
    idx = np.searchsorted(x, grid, side="right") - 1
    return np.where(idx >= 0, y[np.clip(idx, 0, None)], np.nan)


def step_grid(curves: pd.DataFrame, points: int) -> np.ndarray:
    """`points` env-step values from 0 to the longest run's last step."""
    end = float(curves["env_steps"].max()) if len(curves) else 1.0
    return np.linspace(0.0, end, points)


def curve_bands(
    curves: pd.DataFrame, group: str, grid: np.ndarray, value: str = "best_so_far"
) -> pd.DataFrame:
    """Per group and grid point: median, 25th and 75th percentile over runs, and n runs."""
    rows = []
    for key, runs in curves.groupby(group, sort=False):
        values = np.vstack([
            carry_forward(run["env_steps"].to_numpy(), run[value].to_numpy(), grid)
            for _, run in runs.groupby(["experiment", "seed"], sort=True)
        ])
        n = np.sum(~np.isnan(values), axis=0)
        with warnings.catch_warnings():  # all-NaN grid points (before a run's first row)
            warnings.simplefilter("ignore", RuntimeWarning)
            q25, med, q75 = np.nanpercentile(values, [25, 50, 75], axis=0)
        rows.append(pd.DataFrame({group: key, "env_steps": grid, "median": med, "q25": q25,
                                  "q75": q75, "n": n}))
    return pd.concat(rows, ignore_index=True) if rows else pd.DataFrame(
        columns=[group, "env_steps", "median", "q25", "q75", "n"])


def threshold_of(summary: pd.DataFrame) -> float:
    """The solve threshold of an environment's runs (NaN when it has none)."""
    values = pd.to_numeric(summary.get("solve_threshold", pd.Series(dtype=float)), errors="coerce").dropna()
    return float(values.iloc[0]) if len(values) else math.nan


def solved_counts(summary: pd.DataFrame) -> pd.DataFrame:
    """Per slug and label: runs, runs solved and the fraction solved."""
    frame = summary.assign(solved=summary["solved"].astype(bool))
    out = frame.groupby(["slug", "label"], sort=False).agg(runs=("solved", "size"), solved=("solved", "sum"))
    out = out.reset_index()
    out["fraction"] = out["solved"] / out["runs"]
    return out


def best_run(summary: pd.DataFrame, slug: str, tree_only: bool = True) -> pd.Series | None:
    """The run of an environment with the highest test score (ties: table order, then seed)."""
    frame = summary[summary["slug"] == slug]
    if tree_only:
        frame = frame[frame["label"].astype(str).str.startswith("tree/")]
    frame = frame.dropna(subset=["test_mean"])
    if frame.empty:
        return None
    order = {e: i for i, e in enumerate(dict.fromkeys(frame["experiment"]))}
    frame = frame.assign(_order=frame["experiment"].map(order))
    best = frame.sort_values(["test_mean", "_order", "seed"], ascending=[False, True, True], kind="stable")
    return best.iloc[0].drop("_order")


def swept_columns(summary: pd.DataFrame) -> list[str]:
    """Config columns whose value differs between the experiments of one environment."""
    out = []
    for column in CONFIG_COLUMNS:
        if column in summary.columns:
            per_experiment = summary.groupby("experiment")[column].first()
            if per_experiment.astype(str).nunique() > 1:
                out.append(column)
    return out


def missing_note(missing: pd.DataFrame, slug: str | None = None, expected: int | None = None) -> str | None:
    """A footnote naming the runs of the table that results/ lacks (None when complete)."""
    if missing is None or missing.empty:
        return None
    rows = missing if slug is None else missing[missing["slug"] == slug]
    if rows.empty:
        return None
    names = ", ".join(f"{e}/seed{s}" for e, s in zip(rows["experiment"], rows["seed"]))
    total = f" of {expected}" if expected else ""
    return textwrap.fill(f"Missing {len(rows)}{total} runs (not drawn): {names}.", 110)


# ---- drawing helpers ------------------------------------------------------------------------
def _figure(width: float = 6.0, height: float = 3.6, ncols: int = 1, **kw: Any):
    import matplotlib.pyplot as plt

    return plt.subplots(1, ncols, figsize=(width, height), squeeze=False, **kw)


def _note(fig, note: str | None) -> None:
    if note:
        fig.text(0.0, 0.0, note, ha="left", va="top", fontsize=7, color="#444444",
                 transform=fig.transFigure)


def _empty(ax, text: str) -> None:
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, color="#666666")
    ax.set_xticks([])
    ax.set_yticks([])


def _steps_axis(ax) -> None:
    from matplotlib.ticker import EngFormatter

    ax.xaxis.set_major_formatter(EngFormatter(sep=""))
    ax.set_xlabel("environment steps")


def _threshold(ax, value: float, horizontal: bool = True) -> None:
    if math.isfinite(value):
        (ax.axhline if horizontal else ax.axvline)(value, **style.THRESHOLD_STYLE, label="solve threshold")


def _title(summary: pd.DataFrame, what: str) -> str:
    from .experiments import env_display

    if summary.empty:
        return what
    row = summary.iloc[0]
    return f"{env_display(row['env'], row['env_kwargs'])}: {what}"


# ---- the figures ----------------------------------------------------------------------------
#: the two panels of `learning_curves`: curves.csv column and y label
CURVE_PANELS = (
    ("best_so_far", "best training return so far"),
    ("incumbent_val", "incumbent's validation return"),
)


def learning_curves(
    summary: pd.DataFrame, curves: pd.DataFrame, slug: str, missing: pd.DataFrame | None = None,
    grid_points: int = 200,
):
    """Against env steps, median over seeds with the IQR band and the threshold: the best
    training return so far (the optimizer's view: the best of a generation's means over a
    few episodes, optimistic) and the incumbent's mean return on the fixed validation
    episodes (what the run would return if it stopped there)."""
    s, c = summary[summary["slug"] == slug], curves[curves["slug"] == slug]
    group = group_column(s)
    fig, axes = _figure(width=10.0, ncols=2, sharey=True)
    if c.empty:
        for ax in axes[0]:
            _empty(ax, "no runs yet")
    else:
        grid = step_grid(c, grid_points)
        colors = style.group_colors(groups_in_order(s, group))
        for ax, (value, ylabel) in zip(axes[0], CURVE_PANELS):
            bands = curve_bands(c, group, grid, value)
            for key in groups_in_order(s, group):
                b = bands[bands[group] == key]
                n = int(s[s[group] == key].shape[0])
                ax.plot(b["env_steps"], b["median"], color=colors[key], label=f"{key} (n={n})")
                ax.fill_between(b["env_steps"], b["q25"], b["q75"], color=colors[key], alpha=0.2, linewidth=0)
            _threshold(ax, threshold_of(s))
            _steps_axis(ax)
            ax.set_ylabel(ylabel)
            ax.yaxis.set_tick_params(labelleft=True)
        axes[0, 1].legend(loc="best")
    axes[0, 0].set_title("training (optimistic)")
    axes[0, 1].set_title("validation (fixed episodes)")
    fig.suptitle(_title(s, "learning curves (median, IQR)"), fontweight="bold")
    _note(fig, missing_note(missing, slug))
    return fig


def _jitter(n: int, width: float = 0.12, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-width, width, n)


def score_boxes(summary: pd.DataFrame, slug: str, missing: pd.DataFrame | None = None):
    """Final test score per label: a box over the seeds, each seed a point, the IQM a diamond."""
    from scipy.stats import trim_mean

    s = summary[summary["slug"] == slug].dropna(subset=["test_mean"])
    group = group_column(s)
    keys = groups_in_order(s, group)
    fig, axes = _figure(width=max(4.0, 1.1 * len(keys) + 1.5))
    ax = axes[0, 0]
    if s.empty:
        _empty(ax, "no runs yet")
    else:
        colors = style.group_colors(keys)
        data = [s[s[group] == k]["test_mean"].to_numpy(float) for k in keys]
        box = ax.boxplot(data, positions=range(len(keys)), widths=0.5, showfliers=False,
                         patch_artist=True, medianprops={"color": "#333333"})
        for patch, k in zip(box["boxes"], keys):
            patch.set_facecolor(colors[k])
            patch.set_alpha(0.3)
        for i, (k, y) in enumerate(zip(keys, data)):
            ax.scatter(i + _jitter(len(y), seed=i), y, s=24, color=colors[k], zorder=3,
                       edgecolor="black", linewidth=0.4)
            ax.scatter([i], [trim_mean(y, 0.25)], marker="D", s=30, color="black", zorder=4,
                       label="IQM" if i == 0 else None)
        _threshold(ax, threshold_of(s))
        ax.set_xticks(range(len(keys)), keys, rotation=20 if len(keys) > 4 else 0)
        ax.set_ylabel("test return (mean over episodes)")
        ax.legend(loc="best")
    ax.set_title(_title(s, "test scores"))
    _note(fig, missing_note(missing, slug))
    return fig


def solved_fraction(summary: pd.DataFrame, missing: pd.DataFrame | None = None):
    """Fraction of seeds solved, one panel per environment, one bar per label."""
    slugs = list(dict.fromkeys(summary["slug"])) if not summary.empty else []
    fig, axes = _figure(width=max(4.0, 3.0 * max(len(slugs), 1)), ncols=max(len(slugs), 1), sharey=True)
    if not slugs:
        _empty(axes[0, 0], "no runs yet")
    counts = solved_counts(summary) if slugs else None
    for ax, slug in zip(axes[0], slugs):
        s = summary[summary["slug"] == slug]
        c = counts[counts["slug"] == slug].set_index("label")
        keys = style.labels_in_order(c.index)
        ax.bar(range(len(keys)), [c.loc[k, "fraction"] for k in keys],
               color=[style.color(k) for k in keys], width=0.7)
        for i, k in enumerate(keys):
            ax.text(i, c.loc[k, "fraction"] + 0.02, f"{int(c.loc[k, 'solved'])}/{int(c.loc[k, 'runs'])}",
                    ha="center", va="bottom", fontsize=8)
        ax.set_xticks(range(len(keys)), keys, rotation=45, ha="right")
        ax.set_ylim(0, 1.12)
        ax.set_title(_title(s, "")[:-2], fontsize=9)
    axes[0, 0].set_ylabel("fraction of seeds solved")
    _note(fig, missing_note(missing))
    return fig


def tree_growth(
    summary: pd.DataFrame, curves: pd.DataFrame, slug: str, missing: pd.DataFrame | None = None,
    grid_points: int = 200,
):
    """Tree size against env steps: each run thin, the median per group bold, growths ticked."""
    s = summary[(summary["slug"] == slug) & summary["label"].astype(str).str.startswith("tree/")]
    c = curves[(curves["slug"] == slug) & curves["label"].astype(str).str.startswith("tree/")]
    c = size_during_generations(c)
    group = group_column(s)
    fig, axes = _figure()
    ax = axes[0, 0]
    if c.empty:
        _empty(ax, "no tree runs yet")
    else:
        keys = groups_in_order(s, group)
        colors = style.group_colors(keys)
        for (key, _, _), run in c.groupby([group, "experiment", "seed"], sort=True):
            ax.step(run["env_steps"], run["n_nodes"], where="post", color=colors[key], alpha=0.45, linewidth=0.9)
            grown = run[run["n_nodes"].diff() > 0]
            ax.plot(grown["env_steps"], grown["n_nodes"], "|", color=colors[key], markersize=10,
                    markeredgewidth=1.5, alpha=0.8)
        bands = curve_bands(c, group, step_grid(c, grid_points), value="n_nodes")
        for key in keys:
            b = bands[bands[group] == key]
            ax.step(b["env_steps"], b["median"], where="post", color=colors[key], linewidth=2,
                    label=f"{key} (median)")
        max_nodes = pd.to_numeric(s.get("max_nodes"), errors="coerce").max() if "max_nodes" in s else math.nan
        if math.isfinite(max_nodes):
            ax.axhline(max_nodes, color="#999999", linestyle=":", linewidth=1, label="max_nodes")
        _steps_axis(ax)
        ax.set_ylabel("nodes")
        ax.legend(loc="best")
    ax.set_title(_title(s, "tree size (| = growth)"))
    _note(fig, missing_note(missing, slug))
    return fig


def size_during_generations(curves: pd.DataFrame) -> pd.DataFrame:
    """Curves with each generation's tree size placed at the env steps where it started.

    log.csv records a generation at its end, before a growth decided then; the tree a
    generation evaluated held from the previous row's env steps (0 for the first) to its own.
    """
    if curves.empty:
        return curves
    start = curves.groupby(["experiment", "seed"], sort=False)["env_steps"].shift(1).fillna(0)
    return curves.assign(env_steps=start)


# ---- the tree diagram (best_tree) -----------------------------------------------------------
TREE_FONT = 9.0
"""Points: the text in the node boxes (the visit counts and edge labels are a point smaller)."""
TREE_WRAP = 42
"""Characters: a longer line of a box wraps between terms."""
_GAP_X, _GAP_Y, _MARGIN = 0.25, 0.45, 0.1  # inches between sibling subtrees, between levels, around


def _num(x: float) -> str:
    """`x` to 2 significant digits, without exponents for magnitudes up to 10^6."""
    text = f"{x:#.2g}".rstrip(".")  # '#' keeps the zero of 1.0
    return f"{x:.0f}" if "e+" in text and abs(x) < 1e6 else text


def _terms(weights: np.ndarray, names: Sequence[str], max_terms: int) -> list[str]:
    """`w . [x, 1]` as signed terms '1.8 y', '- 3.5 vy': the `max_terms` largest |w| (the
    bias competing with the features), in feature order, then '+ ...' when some were left out."""
    w = np.asarray(weights, dtype=float)
    nonzero = [i for i in range(len(w)) if float(_num(abs(w[i]))) != 0]
    keep = sorted(sorted(nonzero, key=lambda i: (-abs(w[i]), i))[:max_terms])
    terms = []
    for i in keep:
        mag = _num(abs(w[i])) + ("" if i == len(w) - 1 else f" {names[i]}")
        sign = "-" if w[i] < 0 else "+"
        terms.append((f"{sign} " if terms else ("-" if sign == "-" else "")) + mag)
    if len(keep) < len(nonzero):
        terms.append("+ ...")
    return terms or ["0"]


def _wrap(first: str, terms: list[str], last: str = "", width: int = TREE_WRAP) -> list[str]:
    """`first` + the terms joined by spaces + `last`, broken between terms into indented lines
    (never before a closing '+ ...', which stays with the term it follows)."""
    lines, line = [], first
    for k, term in enumerate(terms):
        term += last if k == len(terms) - 1 else ""
        if line.strip() and len(line) + 1 + len(term) > width and not term.startswith("+ ..."):
            lines.append(line)
            line = "    " + term
        else:
            line += ("" if line.endswith(("(", "[", " ")) or not line else " ") + term
    return lines + [line]


def node_label(node, names: Sequence[str], actions: Sequence[str], discrete: bool) -> str:
    """The text of a node's box: a split's equation '... > 0' (4 largest terms), or what a
    leaf does: its action (constant), one rule per action of its 3 largest terms (linear)."""
    fn = node.fn
    if not node.is_leaf:
        return "\n".join(_wrap("", _terms(fn.weights, names, 4), " > 0"))
    if fn.name == "constant":
        w = np.asarray(fn.weights, dtype=float)
        if discrete:
            return str(actions[int(np.argmax(w))])
        if len(w) == 1:
            return f"{actions[0]} = {_num(w[0])}"
        shown = [_num(v) for v in w[:6]] + (["..."] if len(w) > 6 else [])
        return "\n".join(_wrap("[", [v + "," for v in shown[:-1]] + shown[-1:], "]"))
    squash = fn.name == "perceptron"
    lines = ["argmax of"] if discrete and len(actions) > 1 else []
    if squash and not discrete:
        lines.append("σ mapped onto the action range:")
    for a, row in zip(actions, fn.matrix):
        head = f"{a}: " if discrete else f"{a} = "
        lines += _wrap(head + ("σ(" if squash else ""), _terms(row, names, 3), ")" if squash else "")
    return "\n".join(lines)


def _subtree_widths(node, width: dict[int, float]) -> dict[int, float]:
    """Node id -> width of the strip its subtree takes: its box, or its children side by side."""
    block: dict[int, float] = {}

    def walk(n) -> float:
        w = width[id(n)]
        if not n.is_leaf:
            w = max(w, walk(n.left) + _GAP_X + walk(n.right))
        block[id(n)] = w
        return w

    walk(node)
    return block


def _place(node, block: dict[int, float], width: dict[int, float]) -> dict[int, float]:
    """Node id -> x of its box's centre: subtrees in disjoint strips in leaf order, a split
    centred over its children as far as its own strip allows, so no two boxes overlap."""
    x: dict[int, float] = {}

    def walk(n, left: float) -> None:
        if n.is_leaf:
            x[id(n)] = left + block[id(n)] / 2
            return
        inner = block[id(n.left)] + _GAP_X + block[id(n.right)]
        start = left + (block[id(n)] - inner) / 2
        walk(n.left, start)
        walk(n.right, start + block[id(n.left)] + _GAP_X)
        half = width[id(n)] / 2
        centre = (x[id(n.left)] + x[id(n.right)]) / 2
        x[id(n)] = min(max(centre, left + half), left + block[id(n)] - half)

    walk(node, 0.0)
    return x


def tree_diagram(tree, names: Sequence[str] | None, actions: Sequence[str] | None, discrete: bool,
                 visits: Sequence[int] | None = None, title: str | None = None):
    """A tree drawn top down: splits as square boxes with 'yes' (> 0, left) and 'no' edges,
    leaves as round boxes, visit counts under the boxes (unvisited nodes greyed out).

    Boxes are measured with the renderer first; levels are as tall as their tallest box and
    the figure grows with the tree (data units are inches), so boxes never overlap.
    """
    import matplotlib.pyplot as plt

    names = list(names or (f"x{i}" for i in range(tree.n_inputs)))
    actions = list(actions or (f"a{i}" for i in range(tree.n_outputs)))
    nodes = list(tree.nodes())
    depth: dict[int, int] = {id(tree.root): 0}
    for n in nodes:
        if not n.is_leaf:
            depth[id(n.left)] = depth[id(n.right)] = depth[id(n)] + 1
    fig = plt.figure(figsize=(4.0, 2.0))
    # positions are set by hand; 'none' after the style's constrained engine leaves a
    # placeholder engine, which savefig(bbox_inches="tight") restores as it is (a figure
    # made with layout="none" gets the style's constrained engine back after one save)
    fig.set_layout_engine("none")
    ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
    ax.axis("off")
    boxes, counts = {}, {}
    for i, n in enumerate(nodes):
        unvisited = visits is not None and visits[i] == 0
        if n.is_leaf:
            box = {"boxstyle": "round,pad=0.45", "facecolor": "#e8f1fa", "edgecolor": "#0072B2"}
        else:
            box = {"boxstyle": "square,pad=0.45", "facecolor": "white", "edgecolor": "#333333"}
        if unvisited:
            box.update(facecolor="#f0f0f0", edgecolor="#bbbbbb")
        label = node_label(n, names, actions, discrete)
        boxes[id(n)] = ax.text(0, 0, label, ha="center", va="center", fontsize=TREE_FONT, bbox=box, zorder=3,
                               multialignment="left",
                               color="#999999" if unvisited else "black", linespacing=1.3, gid="tree-node")
        if visits is not None:
            counts[id(n)] = ax.text(0, 0, f"{visits[i]:,} visits", ha="center", va="top", fontsize=TREE_FONT - 1,
                                    color="#777777", zorder=3, gid="tree-visits")
    top = ax.set_title(title or "", loc="center")
    fig.canvas.draw()  # lays out the bbox patches, which are then measured
    renderer, dpi = fig.canvas.get_renderer(), fig.dpi
    size = {k: t.get_bbox_patch().get_window_extent(renderer) for k, t in boxes.items()}
    width = {k: b.width / dpi for k, b in size.items()}
    height = {k: b.height / dpi for k, b in size.items()}
    count_h = {k: t.get_window_extent(renderer).height / dpi + 0.04 for k, t in counts.items()}
    below = {id(n): height[id(n)] + count_h.get(id(n), 0.0) for n in nodes}
    levels = max(depth.values()) + 1
    level_h = [max(below[id(n)] for n in nodes if depth[id(n)] == d) for d in range(levels)]
    level_top = [_MARGIN + sum(level_h[:d]) + _GAP_Y * d for d in range(levels)]
    body_h = level_top[-1] + level_h[-1] + _MARGIN
    block = _subtree_widths(tree.root, width)
    title_w = top.get_window_extent(renderer).width / dpi if title else 0.0
    title_h = top.get_window_extent(renderer).height / dpi + 0.15 if title else 0.0
    fig_w = max(block[id(tree.root)] + 2 * _MARGIN, title_w + 2 * _MARGIN, 2.0)
    shift = (fig_w - block[id(tree.root)]) / 2
    x = {k: v + shift for k, v in _place(tree.root, block, width).items()}
    fig.set_size_inches(fig_w, body_h + title_h)
    ax.set_position((0.0, 0.0, 1.0, body_h / (body_h + title_h)))
    ax.set_xlim(0, fig_w)
    ax.set_ylim(-body_h, 0)
    for n in nodes:
        k, top_y = id(n), -level_top[depth[id(n)]]
        boxes[k].set_position((x[k], top_y - height[k] / 2))
        if k in counts:
            counts[k].set_position((x[k], top_y - height[k] - 0.02))
        if n.is_leaf:
            continue
        y0 = top_y - below[k]
        for child, word in ((n.left, "yes"), (n.right, "no")):
            c = id(child)
            y1 = -level_top[depth[c]]
            ax.plot([x[k], x[c]], [y0, y1], color="#777777", linewidth=1, zorder=1)
            ax.text((x[k] + x[c]) / 2, (y0 + y1) / 2, word, fontsize=TREE_FONT - 1, ha="center", va="center",
                    color="#555555", bbox={"facecolor": "white", "edgecolor": "none", "pad": 0.5}, zorder=2)
    return fig


def best_tree(summary: pd.DataFrame, slug: str, missing: pd.DataFrame | None = None):
    """The best tree run of an environment drawn as a diagram (see `tree_diagram`)."""
    from .records import load_model

    run = best_run(summary, slug)
    fig = None
    if run is not None and Path(run["path"], "tree.json").exists():
        from .tree import prune_with_visits

        model, meta = load_model(Path(run["path"], "tree.json"))
        tree, visits = model.tree, meta.get("visits")
        size = f"{tree.n_nodes} nodes"
        if visits is not None:  # draw what acts on the test episodes (issue 7: pruned trees)
            tree, visits = prune_with_visits(tree, visits)
            if tree.n_nodes < model.tree.n_nodes:
                size = f"{tree.n_nodes} of {model.tree.n_nodes} nodes after pruning unvisited ones"
        title = (f"best tree ({run['label']}, {run['experiment']} seed {int(run['seed'])}, "
                 f"test {float(run['test_mean']):.1f}, {size})")
        fig = tree_diagram(tree, meta.get("feature_names"), meta.get("action_names"),
                           bool(meta.get("discrete", True)), visits,
                           _title(summary[summary["slug"] == slug], title))
    if fig is None:
        fig, axes = _figure(width=4.0, height=2.0)
        _empty(axes[0, 0], "no tree run yet")
    _note(fig, missing_note(missing, slug))
    return fig


def _stats():
    from . import stats  # lazily: only the statistics figures need scipy's bootstrap helpers

    return stats


def iqm_ci(
    summary: pd.DataFrame, slug: str, missing: pd.DataFrame | None = None, reps: int = 2000,
    alpha: float = 0.05, seed: int = 0,
):
    """Interquartile mean of the test score per label with its stratified bootstrap CI."""
    s = summary[summary["slug"] == slug]
    group = group_column(s)
    keys = groups_in_order(s, group)
    fig, axes = _figure(height=max(2.0, 0.45 * len(keys) + 1.2))
    ax = axes[0, 0]
    if s.empty:
        _empty(ax, "no runs yet")
    else:
        table = _stats().summarize(s, by=group, reps=reps, alpha=alpha, seed=seed).set_index(group)
        colors = style.group_colors(keys)
        for i, k in enumerate(keys):
            r = table.loc[k]
            ax.errorbar([r["iqm"]], [i], xerr=[[r["iqm"] - r["iqm_lo"]], [r["iqm_hi"] - r["iqm"]]],
                        fmt="o", color=colors[k], capsize=3, markersize=6)
            ax.text(r["iqm_hi"], i, f"  n={int(r['n'])}", va="center", fontsize=8, color="#444444")
        ax.set_yticks(range(len(keys)), keys)
        ax.invert_yaxis()
        ax.margins(x=0.15)  # room for the n= labels
        _threshold(ax, threshold_of(s), horizontal=False)
        ax.set_xlabel(f"IQM of test return ({100 * (1 - alpha):.0f}% bootstrap CI)")
    ax.set_title(_title(s, "interquartile mean"))
    _note(fig, missing_note(missing, slug))
    return fig


def improvement(
    summary: pd.DataFrame, slug: str, missing: pd.DataFrame | None = None, reps: int = 2000,
    alpha: float = 0.05, seed: int = 0,
):
    """Probability that each tree variant beats each baseline on test score, with CI."""
    s = summary[summary["slug"] == slug]
    table = _stats().improvement_table(s, reps=reps, alpha=alpha, seed=seed) if not s.empty else pd.DataFrame()
    fig, axes = _figure(height=max(2.0, 0.4 * len(table) + 1.2))
    ax = axes[0, 0]
    if table.empty:
        _empty(ax, "no tree and baseline runs to compare")
    else:
        for i, r in enumerate(table.itertuples()):
            ax.errorbar([r.poi], [i], xerr=[[r.poi - r.poi_lo], [r.poi_hi - r.poi]], fmt="o",
                        color=style.color(r.label_x), capsize=3, markersize=6)
        ax.set_yticks(range(len(table)), [f"P({x} > {y})" for x, y in zip(table["label_x"], table["label_y"])])
        ax.invert_yaxis()
        ax.axvline(0.5, **style.THRESHOLD_STYLE)
        ax.set_xlim(0, 1)
        ax.set_xlabel(f"probability of improvement ({100 * (1 - alpha):.0f}% bootstrap CI)")
    ax.set_title(_title(s, "tree vs baselines"))
    _note(fig, missing_note(missing, slug))
    return fig


def sweep(summary: pd.DataFrame, slug: str, missing: pd.DataFrame | None = None):
    """Final test score against each hyperparameter that varies between experiments."""
    s = summary[summary["slug"] == slug].dropna(subset=["test_mean"])
    columns = swept_columns(s) or ["experiment"]
    fig, axes = _figure(width=max(4.0, 3.2 * len(columns)), ncols=len(columns), sharey=True)
    for ax, column in zip(axes[0], columns):
        values = sorted(s[column].dropna().unique(), key=_sort_key)
        for label in style.labels_in_order(s["label"]):
            rows = s[s["label"] == label]
            xs = [values.index(v) for v in rows[column]]
            ax.scatter(np.asarray(xs) + _jitter(len(xs), 0.08), rows["test_mean"], s=14,
                       color=style.color(label), alpha=0.7, label=label)
            medians = [rows[rows[column] == v]["test_mean"].median() for v in values]
            ax.plot(range(len(values)), medians, "-", color=style.color(label), linewidth=1.2)
        ax.set_xticks(range(len(values)), [_fmt_value(v) for v in values])
        ax.set_xlabel(column)
        _threshold(ax, threshold_of(s))
    axes[0, 0].set_ylabel("test return")
    axes[0, 0].legend(loc="best")
    fig.suptitle(_title(s, "sweep (points: runs; lines: medians)"), fontsize=10, fontweight="bold")
    _note(fig, missing_note(missing, slug))
    return fig


def _sort_key(v: Any) -> tuple:
    try:
        return (0, float(v), "")
    except (TypeError, ValueError):
        return (1, 0.0, str(v))


def _fmt_value(v: Any) -> str:
    if isinstance(v, float) and v.is_integer():
        return str(int(v))
    return str(v)


# ---- the pipeline's entry point -------------------------------------------------------------
PER_ENV = {
    "curves": "learning_curves", "scores": "score_boxes", "growth": "tree_growth",
    "tree": "best_tree", "iqm": "iqm_ci", "poi": "improvement", "sweep": "sweep",
}
"""Figure kind (the file name's first part, `{kind}_{slug}.pdf`) -> drawing function."""


def save(fig, paths: Sequence[str | Path], dpi: int = 200) -> None:
    """Write a figure to each path (PDF, PNG, ...) without timestamps, so reruns are identical."""
    import matplotlib.pyplot as plt

    for path in paths:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        fmt = path.suffix.lstrip(".").lower()
        metadata = {"pdf": {"CreationDate": None, "ModDate": None}, "png": {"Software": None}}.get(fmt)
        fig.savefig(path, dpi=dpi, metadata=metadata)
    plt.close(fig)


def make_figure(
    kind: str, summary_csv: str | Path, curves_csv: str | Path, missing_csv: str | Path,
    outputs: Sequence[str | Path], slug: str | None = None, options: dict[str, Any] | None = None,
) -> None:
    """Draw one figure kind (for one env `slug`, or all for `solved`) from results/ files."""
    options = dict(options or {})
    summary = pd.read_csv(summary_csv)
    missing = read_missing(missing_csv)
    dpi = int(options.pop("dpi", 200))
    grid_points = int(options.pop("grid_points", 200))
    with style.use():
        if kind == "solved":
            fig = solved_fraction(summary, missing)
        elif kind in ("curves", "growth"):
            curves = pd.read_csv(curves_csv)
            fig = globals()[PER_ENV[kind]](summary, curves, slug, missing, grid_points=grid_points)
        elif kind in ("iqm", "poi"):
            fig = globals()[PER_ENV[kind]](summary, slug, missing, **options)
        elif kind in PER_ENV:
            fig = globals()[PER_ENV[kind]](summary, slug, missing)
        else:
            raise ValueError(f"unknown figure kind {kind!r}; known: solved, {', '.join(PER_ENV)}")
        save(fig, outputs, dpi=dpi)
