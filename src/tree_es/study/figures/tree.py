"""The best tree of an environment drawn as a diagram (thesis ch. 3; the trees of ch. 2).

Splits are square boxes with their full linear test ('... > 0' sends an input left, "yes"),
leaves round boxes with what they do; every rule is written out whole, wrapped between
terms, since the point of a tree policy is that its rules can be read. Visit counts over
the test episodes stand under the boxes; unvisited nodes are pruned before drawing.
"""

from __future__ import annotations

import textwrap
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..aggregate import best_run
from .common import FigureData, FigureOptions, empty, missing_note, new_figure, note, title

TREE_FONT = 9.0
"""Points: the text in the node boxes (the visit counts and edge labels are a point smaller)."""
PRINT_WIDTH, PRINT_HEIGHT = 6.3, 4.8
"""Inches the chapter prints a tree figure in at most (the text width, half the text height)."""
MIN_PRINT_FONT = 7.0
"""Points: the smallest text of a tree figure at print size; a tree whose full rules would print
smaller is drawn with numbered nodes, its rules in the env's rules table."""
TITLE_WRAP = 60
"""Characters: the title wraps, so it never makes the figure wider than its tree."""
TREE_WRAP = 42
"""Characters: a longer line of a box wraps between terms."""
_GAP_X, _GAP_Y, _MARGIN = 0.25, 0.45, 0.1  # inches between sibling subtrees, between levels, around


def _num(x: float) -> str:
    """`x` to 2 significant digits, without exponents for magnitudes up to 10^6."""
    text = f"{x:#.2g}".rstrip(".")  # '#' keeps the zero of 1.0
    return f"{x:.0f}" if "e+" in text and abs(x) < 1e6 else text


def _terms(weights: np.ndarray, names: Sequence[str]) -> list[str]:
    """`w . [x, 1]` as signed terms '1.8 y', '- 3.5 vy', every nonzero one (the bias last),
    in feature order: the whole rule, nothing cut off."""
    w = np.asarray(weights, dtype=float)
    terms: list[str] = []
    for i in (i for i in range(len(w)) if float(_num(abs(w[i]))) != 0):
        mag = _num(abs(w[i])) + ("" if i == len(w) - 1 else f" {names[i]}")
        sign = "-" if w[i] < 0 else "+"
        terms.append((f"{sign} " if terms else ("-" if sign == "-" else "")) + mag)
    return terms or ["0"]


def _wrap(first: str, terms: list[str], last: str = "", width: int = TREE_WRAP) -> list[str]:
    """`first` + the terms joined by spaces + `last`, broken between terms into indented lines."""
    lines, line = [], first
    for k, term in enumerate(terms):
        term += last if k == len(terms) - 1 else ""
        if line.strip() and len(line) + 1 + len(term) > width:
            lines.append(line)
            line = "    " + term
        else:
            line += ("" if line.endswith(("(", "[", " ")) or not line else " ") + term
    return lines + [line]


def print_font(fig) -> float:
    """The smallest font of a tree figure once shrunk to the chapter's print size."""
    w, h = fig.get_size_inches()
    return (TREE_FONT - 1) * min(1.0, PRINT_WIDTH / w, PRINT_HEIGHT / h)


def compact_label(node, index: int) -> str:
    """A node's box in the compact drawing: its pre-order number in the saved model, as the
    rules table names it."""
    return f"leaf {index}" if node.is_leaf else f"split {index}"


def node_label(node, names: Sequence[str], actions: Sequence[str], discrete: bool) -> str:
    """The text of a node's box: a split's full equation '... > 0', or what a leaf does: its
    action (constant), one full rule per action (linear, perceptron)."""
    fn = node.fn
    if not node.is_leaf:
        return "\n".join(_wrap("", _terms(fn.weights, names), " > 0"))
    if fn.name == "constant":
        w = np.asarray(fn.weights, dtype=float)
        if discrete:
            return str(actions[int(np.argmax(w))])
        if len(w) == 1:
            return f"{actions[0]} = {_num(w[0])}"
        shown = [_num(v) for v in w]
        return "\n".join(_wrap("[", [v + "," for v in shown[:-1]] + shown[-1:], "]"))
    squash = fn.name == "perceptron"
    lines = ["argmax of"] if discrete and len(actions) > 1 else []
    if squash and not discrete:
        lines.append("σ mapped onto the action range:")
    for a, row in zip(actions, fn.matrix):
        head = f"{a}: " if discrete else f"{a} = "
        lines += _wrap(head + ("σ(" if squash else ""), _terms(row, names), ")" if squash else "")
    return "\n".join(lines)


def _subtree_widths(node, width: dict[int, float]) -> dict[int, float]:
    """Node id -> width of the strip its subtree takes: its box, or its children side by side."""
    block: dict[int, float] = {}

    def walk(n) -> float:
        w = width[n.index]
        if not n.is_leaf:
            w = max(w, walk(n.left) + _GAP_X + walk(n.right))
        block[n.index] = w
        return w

    walk(node)
    return block


def _place(node, block: dict[int, float], width: dict[int, float]) -> dict[int, float]:
    """Node id -> x of its box's centre: subtrees in disjoint strips in leaf order, a split
    centred over its children as far as its own strip allows, so no two boxes overlap."""
    x: dict[int, float] = {}

    def walk(n, left: float) -> None:
        if n.is_leaf:
            x[n.index] = left + block[n.index] / 2
            return
        inner = block[n.left.index] + _GAP_X + block[n.right.index]
        start = left + (block[n.index] - inner) / 2
        walk(n.left, start)
        walk(n.right, start + block[n.left.index] + _GAP_X)
        half = width[n.index] / 2
        centre = (x[n.left.index] + x[n.right.index]) / 2
        x[n.index] = min(max(centre, left + half), left + block[n.index] - half)

    walk(node, 0.0)
    return x


def _node_texts(ax, nodes, names, actions, discrete, visits, ids=None):
    """Each node's box text and visit count, placed at (0, 0) until the layout moves them;
    with `ids` (the saved model's pre-order number of each node), numbered boxes instead of rules."""
    boxes, counts = {}, {}
    for i, n in enumerate(nodes):
        unvisited = visits is not None and visits[i] == 0
        if n.is_leaf:
            box = {"boxstyle": "round,pad=0.45", "facecolor": "#e8f1fa", "edgecolor": "#0072B2"}
        else:
            box = {"boxstyle": "square,pad=0.45", "facecolor": "white", "edgecolor": "#333333"}
        if unvisited:
            box.update(facecolor="#f0f0f0", edgecolor="#bbbbbb")
        label = compact_label(n, ids[i]) if ids is not None else node_label(n, names, actions, discrete)
        boxes[n.index] = ax.text(
            0,
            0,
            label,
            ha="center",
            va="center",
            fontsize=TREE_FONT,
            bbox=box,
            zorder=3,
            multialignment="left",
            color="#999999" if unvisited else "black",
            linespacing=1.3,
            gid="tree-node",
        )
        if visits is not None:
            counts[n.index] = ax.text(
                0,
                0,
                f"{visits[i]:,} visits",
                ha="center",
                va="top",
                fontsize=TREE_FONT - 1,
                color="#777777",
                zorder=3,
                gid="tree-visits",
            )
    return boxes, counts


def _edges(ax, n, x: dict[int, float], y0: float, level_top: list[float], depth: dict[int, int]) -> None:
    """The 'yes' (left) and 'no' (right) edges from a split whose box ends at height y0."""
    for child, word in ((n.left, "yes"), (n.right, "no")):
        c = child.index
        y1 = -level_top[depth[c]]
        ax.plot([x[n.index], x[c]], [y0, y1], color="#777777", linewidth=1, zorder=1)
        ax.text(
            (x[n.index] + x[c]) / 2,
            (y0 + y1) / 2,
            word,
            fontsize=TREE_FONT - 1,
            ha="center",
            va="center",
            color="#555555",
            bbox={"facecolor": "white", "edgecolor": "none", "pad": 0.5},
            zorder=2,
        )


def tree_diagram(
    tree,
    names: Sequence[str] | None,
    actions: Sequence[str] | None,
    discrete: bool,
    visits: Sequence[int] | None = None,
    title: str | None = None,
    ids: Sequence[int] | None = None,
):
    """A tree drawn top down: splits as square boxes with 'yes' (> 0, left) and 'no' edges,
    leaves as round boxes, visit counts under the boxes (unvisited nodes greyed out).

    Boxes are measured with the renderer first; levels are as tall as their tallest box and
    the figure grows with the tree (data units are inches), so boxes never overlap. When the
    full rules would print below MIN_PRINT_FONT, the nodes are drawn numbered instead (`ids`,
    the saved model's pre-order numbers; default: this tree's), their rules left to the table.
    """
    fig = _diagram(tree, names, actions, discrete, visits, title, None)
    if print_font(fig) >= MIN_PRINT_FONT:
        return fig
    import matplotlib.pyplot as plt

    plt.close(fig)
    numbers = list(ids) if ids is not None else list(range(tree.n_nodes))
    return _diagram(tree, names, actions, discrete, visits, title, numbers)


def _diagram(tree, names, actions, discrete, visits, title, ids):
    """`tree_diagram` drawn once: full rules, or numbered nodes with `ids`."""
    import matplotlib.pyplot as plt

    names = list(names or (f"x{i}" for i in range(tree.n_inputs)))
    actions = list(actions or (f"a{i}" for i in range(tree.n_outputs)))
    nodes = list(tree.nodes())
    depth: dict[int, int] = {tree.root.index: 0}
    for n in nodes:
        if not n.is_leaf:
            depth[n.left.index] = depth[n.right.index] = depth[n.index] + 1
    fig = plt.figure(figsize=(4.0, 2.0))
    # positions are set by hand; 'none' after the style's constrained engine leaves a
    # placeholder engine, which savefig(bbox_inches="tight") restores as it is (a figure
    # made with layout="none" gets the style's constrained engine back after one save)
    fig.set_layout_engine("none")
    ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
    ax.axis("off")
    boxes, counts = _node_texts(ax, nodes, names, actions, discrete, visits, ids)
    top = ax.set_title(title or "", loc="center")
    fig.canvas.draw()  # lays out the bbox patches, which are then measured
    renderer, dpi = fig.canvas.get_renderer(), fig.dpi  # type: ignore[attr-defined]  # Agg canvases have it
    size = {k: t.get_bbox_patch().get_window_extent(renderer) for k, t in boxes.items()}
    width = {k: b.width / dpi for k, b in size.items()}
    height = {k: b.height / dpi for k, b in size.items()}
    count_h = {k: t.get_window_extent(renderer).height / dpi + 0.04 for k, t in counts.items()}
    below = {n.index: height[n.index] + count_h.get(n.index, 0.0) for n in nodes}
    levels = max(depth.values()) + 1
    level_h = [max(below[n.index] for n in nodes if depth[n.index] == d) for d in range(levels)]
    level_top = [_MARGIN + sum(level_h[:d]) + _GAP_Y * d for d in range(levels)]
    body_h = level_top[-1] + level_h[-1] + _MARGIN
    block = _subtree_widths(tree.root, width)
    title_w = top.get_window_extent(renderer).width / dpi if title else 0.0
    title_h = top.get_window_extent(renderer).height / dpi + 0.15 if title else 0.0
    fig_w = max(block[tree.root.index] + 2 * _MARGIN, title_w + 2 * _MARGIN, 2.0)
    shift = (fig_w - block[tree.root.index]) / 2
    x = {k: v + shift for k, v in _place(tree.root, block, width).items()}
    fig.set_size_inches(fig_w, body_h + title_h)
    ax.set_position((0.0, 0.0, 1.0, body_h / (body_h + title_h)))
    ax.set_xlim(0, fig_w)
    ax.set_ylim(-body_h, 0)
    for n in nodes:
        k, top_y = n.index, -level_top[depth[n.index]]
        boxes[k].set_position((x[k], top_y - height[k] / 2))
        if k in counts:
            counts[k].set_position((x[k], top_y - height[k] - 0.02))
        if not n.is_leaf:
            _edges(ax, n, x, top_y - below[k], level_top, depth)
    return fig


def node_count(n: int) -> str:
    """The size in the tree figure's title; a one-node tree is named for what it is."""
    return "1 node: a single leaf, no split" if n == 1 else f"{n} nodes"


def best_tree(data: FigureData, slug: str | None, options: FigureOptions):
    """The best tree run of an environment (tree_es.study.aggregate.best_run) as a diagram."""
    from ...modelfile import load_model
    from ...tree import prune_unvisited, prune_with_visits

    run = best_run(data.summary, slug, trees_only=True)
    fig = None
    if run is not None and Path(run["path"], "tree.json").exists():
        model, meta = load_model(Path(run["path"], "tree.json"))
        tree, visits = model.tree, meta.get("visits")
        size = node_count(tree.n_nodes)
        ids = list(range(tree.n_nodes))
        if visits is not None:  # draw what acts on the test episodes, pruned
            _, ids = prune_unvisited(tree, list(visits), return_index=True)
            tree, visits = prune_with_visits(tree, visits)
            if tree.n_nodes < model.tree.n_nodes:
                size = f"{tree.n_nodes} of {model.tree.n_nodes} nodes after pruning unvisited ones"
        what = (
            f"best tree ({run['label']}, {run['experiment']} seed {int(run['seed'])}, "
            f"test {float(run['test_mean']):.1f}, {size})"
        )
        fig = tree_diagram(
            tree,
            meta.get("feature_names"),
            meta.get("action_names"),
            bool(meta.get("discrete", True)),
            visits,
            textwrap.fill(title(data.env(slug), what), TITLE_WRAP),
            ids,
        )
    if fig is None:
        fig, axes = new_figure(width=4.0, height=2.0)
        empty(axes[0, 0], "no tree run yet")
    note(fig, missing_note(data.missing, slug))
    return fig
