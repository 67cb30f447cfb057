"""tree_es.figures and tree_es.style: exact curve statistics, and every figure kind drawn."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from test_aggregate import write_fake_run
from tree_es import figures, style
from tree_es.aggregate import group_column, write_aggregates


def test_carry_forward_holds_the_last_value_and_is_nan_before_the_first():
    grid = np.array([0, 10, 15, 30, 40])
    out = figures.carry_forward([10, 20, 30], [1.0, 2.0, 3.0], grid)
    np.testing.assert_array_equal(out, [np.nan, 1.0, 1.0, 3.0, 3.0])
    # unsorted input is sorted by env steps first
    np.testing.assert_array_equal(figures.carry_forward([30, 10], [3.0, 1.0], grid), [np.nan, 1, 1, 3, 3])


def test_curve_bands_are_median_and_quartiles_over_runs():
    curves = pd.DataFrame({
        "experiment": ["e"] * 5, "seed": [0, 0, 1, 1, 2], "label": ["tree/linear"] * 5,
        "env_steps": [10, 20, 10, 30, 10], "best_so_far": [1.0, 5.0, 3.0, 4.0, 2.0],
    })
    bands = figures.curve_bands(curves, "label", np.array([5.0, 10.0, 20.0, 30.0]))
    assert bands["n"].tolist() == [0, 3, 3, 3]
    assert np.isnan(bands["median"].iloc[0])
    # at 20 steps the runs hold 5, 3 (carried), 2 (carried); at 30: 5, 4, 2
    assert bands["median"].tolist()[1:] == [2.0, 3.0, 4.0]
    assert bands["q25"].tolist()[1:] == [1.5, 2.5, 3.0]
    assert bands["q75"].tolist()[1:] == [2.5, 4.0, 4.5]


def test_every_label_has_its_own_fixed_colour():
    colours = [style.color(label) for label in style.LABEL_ORDER]
    assert len(set(colours)) == len(colours)
    assert set(colours) <= set(style.OKABE_ITO.values())
    assert style.group_colors(["mlp", "tree/linear"]) == {"mlp": style.LABEL_COLORS["mlp"],
                                                          "tree/linear": style.LABEL_COLORS["tree/linear"]}
    assert style.labels_in_order(["mlp", "x", "tree/constant"]) == ["tree/constant", "mlp", "x"]


@pytest.fixture(scope="module")
def results(tmp_path_factory) -> Path:
    """results/ of 2 CartPole experiments (tree/linear and mlp, 2 seeds) and a missing run."""
    root = tmp_path_factory.mktemp("figures")
    expected = []
    for exp, model, seeds in (("tl", "tree", 2), ("mlp", "mlp", 2)):
        for seed in range(seeds):
            write_fake_run(root / "runs" / exp / f"seed{seed}", model=model, seed=seed,
                           test=(400.0 + 50 * seed, 500.0), best=(10.0, 100.0 * (seed + 1), 50.0))
            expected.append({"experiment": exp, "seed": seed, "path": str(root / "runs" / exp / f"seed{seed}")})
    expected.append({"experiment": "tl", "seed": 2, "path": str(root / "runs" / "tl" / "seed2"),
                     "slug": "CartPole-v1", "label": "tree/linear"})
    write_aggregates(expected, root / "summary.csv", root / "curves.csv", root / "missing.csv")
    return root


def _draw(results: Path, kind: str, out: Path, slug: str | None = "CartPole-v1") -> tuple[Path, Path]:
    pdf, png = out / f"{kind}.pdf", out / f"{kind}.png"
    figures.make_figure(kind, results / "summary.csv", results / "curves.csv", results / "missing.csv",
                        [pdf, png], slug=slug, options={"reps": 50, "dpi": 60} if kind in ("iqm", "poi") else {"dpi": 60})
    return pdf, png


@pytest.mark.parametrize("kind", ["curves", "scores", "growth", "tree", "iqm", "poi", "sweep", "solved"])
def test_every_figure_kind_writes_a_pdf_and_a_png(results, tmp_path, kind):
    pdf, png = _draw(results, kind, tmp_path, None if kind == "solved" else "CartPole-v1")
    assert pdf.read_bytes()[:5] == b"%PDF-" and pdf.stat().st_size > 1000
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 1000


def test_figures_are_byte_identical_when_redrawn(results, tmp_path):
    first = _draw(results, "curves", tmp_path / "a")
    second = _draw(results, "curves", tmp_path / "b")
    assert first[0].read_bytes() == second[0].read_bytes()
    assert first[1].read_bytes() == second[1].read_bytes()


def test_learning_curves_use_the_label_colours_and_name_missing_runs(results):
    summary = pd.read_csv(results / "summary.csv")
    curves = pd.read_csv(results / "curves.csv")
    missing = pd.read_csv(results / "missing.csv")
    with style.use():
        fig = figures.learning_curves(summary, curves, "CartPole-v1", missing, grid_points=20)
    assert [ax.get_ylabel() for ax in fig.axes] == ["best training return so far", "incumbent's validation return"]
    for ax in fig.axes:  # both panels: training and validation
        lines = {l.get_label(): l for l in ax.get_lines()}
        assert lines["tree/linear (n=2)"].get_color() == style.LABEL_COLORS["tree/linear"]
        assert lines["mlp (n=2)"].get_color() == style.LABEL_COLORS["mlp"]
    # the validation panel's median is the runs' incumbent_val, carried forward: at the end
    # of the grid it is the median of the runs' last incumbent_val
    tl = curves[(curves["slug"] == "CartPole-v1") & (curves["label"] == "tree/linear")]
    last = tl.sort_values("generation").groupby(["experiment", "seed"])["incumbent_val"].last()
    y = {l.get_label(): l for l in fig.axes[1].get_lines()}["tree/linear (n=2)"].get_ydata()
    assert y[-1] == pytest.approx(float(last.median()))
    notes = [t.get_text() for t in fig.texts if t.get_text() != fig.get_suptitle()]
    assert notes == ["Missing 1 runs (not drawn): tl/seed2."]


def test_best_run_and_swept_columns():
    summary = pd.DataFrame({
        "experiment": ["a", "a", "b", "c"], "seed": [0, 1, 0, 0], "slug": ["E"] * 4,
        "label": ["tree/linear", "tree/linear", "tree/linear", "mlp"], "test_mean": [1.0, 3.0, 3.0, 9.0],
        "popsize": [8, 8, 16, 8], "sigma0": [0.5] * 4,
    })
    best = figures.best_run(summary, "E")
    assert (best["experiment"], best["seed"]) == ("a", 1)  # ties: lowest seed first, mlp excluded
    assert figures.swept_columns(summary) == ["popsize"]
    assert group_column(summary) == "experiment"
    assert group_column(summary[summary["experiment"] != "b"]) == "label"


def test_tree_size_holds_from_the_start_of_each_generation():
    curves = pd.DataFrame({"experiment": ["e"] * 4, "seed": [0, 0, 1, 1], "env_steps": [10, 20, 5, 9],
                           "n_nodes": [1, 3, 1, 1]})
    out = figures.size_during_generations(curves)
    assert out["env_steps"].tolist() == [0, 10, 0, 5]  # generation 2 of seed 0 ran the 3-node tree from 10
    assert out["n_nodes"].tolist() == [1, 3, 1, 1]


LANDER_FEATURES = ["x", "y", "vx", "vy", "angle", "angular_velocity", "left_leg", "right_leg"]
LANDER_ACTIONS = ["noop", "fire_left", "fire_main", "fire_right"]


def test_node_labels_keep_the_largest_terms_to_two_digits():
    from tree_es.functions import make_function
    from tree_es.tree import Node

    split = Node(make_function("linear", 8, 1, np.array([0.1, 1.83, 0, -3.47, 0.2, 0.3, 2.0, 0.05, -1.0])))
    split.left = split.right = Node(make_function("constant", 8, 4, np.array([0.0, 0.0, 1.0, 0.0])))
    assert figures.node_label(split, LANDER_FEATURES, LANDER_ACTIONS, True) == \
        "1.8 y - 3.5 vy + 2.0 left_leg - 1.0 + ... > 0"
    assert figures.node_label(split.left, LANDER_FEATURES, LANDER_ACTIONS, True) == "fire_main"
    rows = np.zeros((4, 9))
    rows[0, [1, 3, 8]] = [1.83, -3.47, 0.004]
    leaf = Node(make_function("linear", 8, 4, rows.ravel()))
    assert figures.node_label(leaf, LANDER_FEATURES, LANDER_ACTIONS, True).split("\n")[:2] == \
        ["argmax of", "noop: 1.8 y - 3.5 vy + 0.0040"]
    box = Node(make_function("constant", 3, 1, np.array([-1.54])))
    assert figures.node_label(box, ["a", "b", "c"], ["torque"], False) == "torque = -1.5"


@pytest.mark.parametrize("depth, leaf", [(1, "linear"), (2, "constant")])
def test_tree_diagram_boxes_never_overlap(depth, leaf):
    from tree_es.tree import Tree

    tree = Tree.complete(depth, 8, 4, leaf, np.random.default_rng(0), init_scale=3.0)
    visits = list(range(1000, 1000 + tree.n_nodes))
    with style.use():
        fig = figures.tree_diagram(tree, LANDER_FEATURES, LANDER_ACTIONS, True, visits, "LunarLander-v3: best tree")
        fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    texts = fig.axes[0].texts
    boxes = [t.get_bbox_patch().get_window_extent(renderer) for t in texts if t.get_gid() == "tree-node"]
    counts = [t.get_window_extent(renderer) for t in texts if t.get_gid() == "tree-visits"]
    assert len(boxes) == len(counts) == tree.n_nodes
    shown = boxes + counts
    for i, a in enumerate(shown):
        assert fig.bbox.contains(a.x0, a.y0) and fig.bbox.contains(a.x1, a.y1)
        for b in shown[i + 1:]:
            assert not a.overlaps(b)
    assert min(t.get_fontsize() for t in texts) >= 8
    edges = [t for t in texts if t.get_text() in ("yes", "no")]
    assert [t.get_text() for t in edges] == ["yes", "no"] * (tree.n_nodes // 2)
    assert all(y.get_position()[0] < n.get_position()[0] for y, n in zip(edges[::2], edges[1::2]))  # yes = left
    import matplotlib.pyplot as plt

    plt.close(fig)
