"""The shared look of every figure: one style file, one colour per model label.

Colours are Okabe & Ito's colour-blind-safe palette (Okabe, Ito 2008, "Color Universal
Design"). A label keeps its colour in every figure of every environment, so a reader
learns it once: tree variants in orange, bluish green and reddish purple, drawn solid; the
continuous baselines in black (linear) and blue (mlp), drawn dashed. No two labels share a
hue family (no sky blue beside blue, no vermillion beside orange), so overlapping curves
stay apart, and the line style separates trees from baselines without colour.

Figures whose groups are experiments (a sweep, the growth comparison) have no fixed colours:
their groups take `GROUP_PALETTE` in order, each also with its own line style and marker
(`group_styles`), so groups stay apart where their lines lie on top of each other, and in
greyscale. A group's look follows its place among the figure's groups, as its colour does.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

STYLE_FILE = Path(__file__).with_name("tree_es.mplstyle")

OKABE_ITO = {
    "orange": "#E69F00",
    "sky blue": "#56B4E9",
    "bluish green": "#009E73",
    "vermillion": "#D55E00",
    "blue": "#0072B2",
    "reddish purple": "#CC79A7",
    "yellow": "#F0E442",
    "black": "#000000",
}
LABEL_ORDER = ("tree/constant", "tree/linear", "tree/perceptron", "linear", "mlp")
LABEL_COLORS = {
    "tree/constant": OKABE_ITO["orange"],
    "tree/linear": OKABE_ITO["bluish green"],
    "tree/perceptron": OKABE_ITO["reddish purple"],
    "linear": OKABE_ITO["black"],
    "mlp": OKABE_ITO["blue"],
}
LABEL_MARKERS = {"tree/constant": "o", "tree/linear": "s", "tree/perceptron": "^", "linear": "D", "mlp": "v"}
THRESHOLD_STYLE = {"color": "#555555", "linestyle": "--", "linewidth": 1.0}


def labels_in_order(labels: Iterable[str]) -> list[str]:
    """Labels in the thesis's order (trees, then baselines), others sorted after them."""
    labels = list(dict.fromkeys(labels))
    return [x for x in LABEL_ORDER if x in labels] + sorted(x for x in labels if x not in LABEL_ORDER)


def color(label: str) -> str:
    """The fixed colour of a model label (grey for labels outside LABEL_ORDER)."""
    return LABEL_COLORS.get(label, "#777777")


GROUP_PALETTE = tuple(
    OKABE_ITO[name]
    for name in ("blue", "orange", "bluish green", "reddish purple", "black", "sky blue", "vermillion", "yellow")
)
"""The colours of groups without a fixed label colour, in order: the most distinct first, and
never orange beside vermillion or blue beside sky blue (nor after wrapping round)."""
GROUP_LINESTYLES: tuple[str | tuple[int, tuple[int, ...]], ...] = ("-", "--", "-.", ":", (0, (5, 1, 1, 1, 1, 1)))
"""Their line styles in order: 5 against 8 colours, so the first 40 groups differ in the pair."""
GROUP_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")
"""Their markers in order, one per colour."""
MARK_EVERY = 0.12
"""Distance between a group's markers, as a fraction of the axes' diagonal."""


@dataclass(frozen=True)
class GroupStyle:
    """How one group of a figure is drawn: its colour, line style and (every `markevery`) marker."""

    color: str
    linestyle: str | tuple[int, tuple[int, ...]] = "-"
    marker: str | None = None
    markevery: tuple[float, float] | None = None

    def line(self) -> dict[str, object]:
        """Keyword arguments of `Axes.plot` / `Axes.step` for the group's line."""
        kw: dict[str, object] = {"color": self.color, "linestyle": self.linestyle}
        if self.marker is not None:
            kw.update(marker=self.marker, markevery=self.markevery)
        return kw


def group_styles(groups: Iterable[str]) -> dict[str, GroupStyle]:
    """Styles for the groups of one figure, fixed by their order.

    Model labels only: each label's fixed colour and line style (`color`, `linestyle`), no
    markers. Otherwise (experiments): the i-th group takes the i-th of `GROUP_PALETTE`,
    `GROUP_LINESTYLES` and `GROUP_MARKERS` (cycling), its markers shifted along the line by a
    fraction of `MARK_EVERY` (`_spread`), so those of overlapping lines fall side by side, not
    on top of each other.
    """
    groups = list(dict.fromkeys(groups))
    if all(g in LABEL_COLORS for g in groups):
        return {g: GroupStyle(LABEL_COLORS[g], linestyle(g)) for g in groups}
    return {
        g: GroupStyle(
            GROUP_PALETTE[i % len(GROUP_PALETTE)],
            GROUP_LINESTYLES[i % len(GROUP_LINESTYLES)],
            GROUP_MARKERS[i % len(GROUP_MARKERS)],
            (MARK_EVERY * _spread(i), MARK_EVERY),
        )
        for i, g in enumerate(groups)
    }


def variant_styles(groups: Iterable[str], labels: Iterable[str]) -> dict[str, GroupStyle]:
    """Styles for groups that are variants of model labels (the growth comparison): each in
    its label's fixed colour, told apart by line style and marker, so the colours keep the
    meaning they have in every other figure."""
    groups, labels = list(groups), list(labels)
    return {
        g: GroupStyle(
            color(label),
            GROUP_LINESTYLES[i % len(GROUP_LINESTYLES)],
            GROUP_MARKERS[i % len(GROUP_MARKERS)],
            (MARK_EVERY * _spread(i), MARK_EVERY),
        )
        for i, (g, label) in enumerate(zip(groups, labels))
    }


def _spread(i: int) -> float:
    """The i-th of 0, 1/2, 1/4, 3/4, 1/8, 5/8, ... (bit-reversed i): the first n of them split
    [0, 1) evenly whenever n is a power of two."""
    out, weight = 0.0, 0.5
    while i:
        out += weight * (i & 1)
        i, weight = i >> 1, weight / 2
    return out


def group_colors(groups: Iterable[str]) -> dict[str, str]:
    """Colours for the groups of one figure: fixed label colours, else `GROUP_PALETTE` in
    order (the colours of `group_styles`)."""
    return {g: s.color for g, s in group_styles(groups).items()}


def linestyle(label: str) -> str:
    """Dashed for the continuous baselines (linear, mlp), solid for trees and anything else."""
    return "--" if label in ("linear", "mlp") else "-"


def marker(label: str) -> str:
    """The fixed marker of a label (circles for unknown ones)."""
    return LABEL_MARKERS.get(label, "o")


@contextlib.contextmanager
def use() -> Iterator[None]:
    """Draw with the shared style (matplotlib's non-interactive Agg backend)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with plt.style.context(str(STYLE_FILE)):
        yield
