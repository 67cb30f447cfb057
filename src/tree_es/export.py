"""Readable trees (thesis 2.3.3: interpretability): a text export and a Graphviz DOT export.

The text export follows scikit-learn's `export_text`: one line per split, written as the
equation of its linear function over the named (scaled) observation features, `> 0` going
left; one line per leaf with the action it takes (constant leaves), or its linear rule.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .functions import Linear
from .tree import Node, Tree


def _num(x: float, digits: int) -> str:
    return f"{x:.{digits}g}"


def equation(weights: np.ndarray, names: Sequence[str], digits: int = 3, max_terms: int = 0) -> str:
    """`w . [x, 1]` as text: '0.52*angle - 1.3*vy + 0.1'. Terms sorted by |w| when truncated."""
    w, bias = np.asarray(weights[:-1]), float(weights[-1])
    order = list(range(len(w)))
    if max_terms and len(order) > max_terms:
        order = sorted(order, key=lambda i: -abs(w[i]))[:max_terms]
        order.sort()
    parts: list[str] = []
    for i in order:
        if w[i] == 0:
            continue
        sign = "-" if w[i] < 0 else "+"
        parts.append(f"{sign} {_num(abs(w[i]), digits)}*{names[i]}")
    parts.append(f"{'-' if bias < 0 else '+'} {_num(abs(bias), digits)}")
    if max_terms and len(w) > max_terms:
        parts.append("+ ...")  # terms with small weights left out
    text = " ".join(parts)
    return text[2:] if text.startswith("+ ") else "-" + text[2:]


def leaf_text(
    node: Node,
    feature_names: Sequence[str],
    action_names: Sequence[str],
    discrete: bool,
    digits: int = 3,
    max_terms: int = 0,
) -> str:
    """What a leaf does, in words."""
    fn = node.fn
    if fn.name == "constant":
        w = fn.weights
        if discrete:
            return f"action: {action_names[int(np.argmax(w))]}"
        return "action: " + ", ".join(f"{a}={_num(v, digits)}" for a, v in zip(action_names, w))
    rows = fn.matrix  # type: ignore[attr-defined]
    wrap = "sigmoid" if fn.name == "perceptron" else ""
    if discrete:
        return "action: argmax of " + "; ".join(
            f"{a}: {wrap}({equation(r, feature_names, digits, max_terms)})"
            if wrap
            else f"{a}: {equation(r, feature_names, digits, max_terms)}"
            for a, r in zip(action_names, rows)
        )
    return "action: " + "; ".join(
        f"{a} = {wrap}({equation(r, feature_names, digits, max_terms)})"
        if wrap
        else f"{a} = {equation(r, feature_names, digits, max_terms)}"
        for a, r in zip(action_names, rows)
    )


def export_text(
    tree: Tree,
    feature_names: Sequence[str],
    action_names: Sequence[str],
    discrete: bool = True,
    visits: Sequence[int] | None = None,
    digits: int = 3,
) -> str:
    """The tree as indented text, one split or leaf per line (optionally with visit counts)."""
    lines: list[str] = []

    def stat(node: Node) -> str:
        return f"  [visits {visits[node.index]}]" if visits is not None else ""

    def leaf_lines(node: Node, bar: str) -> None:
        text = leaf_text(node, feature_names, action_names, discrete, digits)
        head, _, rest = text.partition(" of " if discrete and node.fn.name != "constant" else "\0")
        if not rest and node.fn.name != "constant" and ": " in text:
            head, rest = text.split(": ", 1)
        if rest and node.fn.name != "constant":
            lines.append(f"{bar}|--- {head}{' of' if discrete else ''}:{stat(node)}")
            for part in rest.split("; "):
                lines.append(f"{bar}|       {part}")
        else:
            lines.append(f"{bar}|--- {text}{stat(node)}")

    def walk(node: Node, depth: int) -> None:
        bar = "|   " * depth
        if node.is_leaf:
            leaf_lines(node, bar)
            return
        eq = equation(node.fn.weights, feature_names, digits)
        lines.append(f"{bar}|--- {eq} > 0{stat(node)}")
        walk(node.left, depth + 1)  # type: ignore[arg-type]
        lines.append(f"{bar}|--- {eq} <= 0")
        walk(node.right, depth + 1)  # type: ignore[arg-type]

    if tree.root.is_leaf:
        leaf_lines(tree.root, "")
    else:
        walk(tree.root, 0)
    return "\n".join(lines)


def export_dot(
    tree: Tree,
    feature_names: Sequence[str],
    action_names: Sequence[str],
    discrete: bool = True,
    visits: Sequence[int] | None = None,
    digits: int = 2,
) -> str:
    """The tree in Graphviz DOT: splits as boxes with their equation, leaves as actions."""
    nodes = list(tree.nodes())
    out = [
        "digraph tree {",
        '  node [fontname="Helvetica", fontsize=10];',
        '  edge [fontname="Helvetica", fontsize=9];',
    ]
    for i, n in enumerate(nodes):
        extra = f"\\nvisits {visits[i]}" if visits is not None else ""
        if n.is_leaf:
            label = leaf_text(n, feature_names, action_names, discrete, digits, max_terms=4).replace("; ", "\\n")
            out.append(f'  n{i} [shape=ellipse, style=filled, fillcolor="#e8f1fa", label="{_esc(label)}{extra}"];')
        else:
            label = equation(n.fn.weights, feature_names, digits, max_terms=4) + " > 0"
            out.append(f'  n{i} [shape=box, label="{_esc(label)}{extra}"];')
    for i, n in enumerate(nodes):
        if not n.is_leaf:
            out.append(f'  n{i} -> n{n.left.index} [label="yes"];')  # type: ignore[union-attr]
            out.append(f'  n{i} -> n{n.right.index} [label="no"];')  # type: ignore[union-attr]
    out.append("}")
    return "\n".join(out)


def _esc(s: str) -> str:
    return s.replace('"', '\\"')


__all__ = ["equation", "export_text", "export_dot", "leaf_text", "Linear"]
