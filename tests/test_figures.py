"""tree_es.study.figures and tree_es.study.style: exact curve statistics, every figure kind drawn,
and what the figures show read back from the matplotlib objects."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from test_aggregate import write_fake_run

from tree_es.study import figures, stats, style
from tree_es.study.aggregate import best_run, group_column, write_aggregates
from tree_es.study.budget import STEPS, WALL
from tree_es.study.figures.common import (
    STEPS_LABEL,
    FigureData,
    FigureOptions,
    carry_forward,
    curve_bands,
    swept_columns,
    wall_unit,
)
from tree_es.study.figures.curves import learning_curves, learning_curves_wall, size_during_generations
from tree_es.study.figures.tree import node_label, tree_diagram


def test_carry_forward_holds_the_last_value_and_is_nan_before_the_first():
    grid = np.array([0, 10, 15, 30, 40])
    out = carry_forward([10, 20, 30], [1.0, 2.0, 3.0], grid)
    np.testing.assert_array_equal(out, [np.nan, 1.0, 1.0, 3.0, 3.0])
    # unsorted input is sorted by env steps first
    np.testing.assert_array_equal(carry_forward([30, 10], [3.0, 1.0], grid), [np.nan, 1, 1, 3, 3])


def test_curve_bands_are_the_iqm_over_runs_with_a_bootstrap_band():
    curves = pd.DataFrame(
        {
            "experiment": ["e"] * 6,
            "seed": [0, 0, 1, 1, 2, 3],
            "label": ["tree/linear"] * 6,
            "env_steps": [10, 20, 10, 30, 10, 10],
            "best_so_far": [1.0, 5.0, 3.0, 4.0, 2.0, 9.0],
        }
    )
    bands = curve_bands(curves, "label", np.array([5.0, 10.0, 20.0, 30.0]), reps=300, seed=1, x="env_steps")
    assert bands["env_steps"].tolist() == [5.0, 10.0, 20.0, 30.0]
    assert bands["n"].tolist() == [0, 4, 4, 4]
    assert np.isnan(bands["iqm"].iloc[0]) and np.isnan(bands["lo"].iloc[0])
    # at 10 steps the runs hold 1, 3, 2, 9: the IQM trims one from each end -> (2 + 3) / 2
    # (the mean would be 3.75); at 20: 5, 3, 2, 9 -> 4; at 30: 5, 4, 2, 9 -> 4.5
    assert bands["iqm"].tolist()[1:] == [2.5, 4.0, 4.5]
    for i, held in ((1, [1.0, 3.0, 2.0, 9.0]), (3, [5.0, 4.0, 2.0, 9.0])):
        assert (bands["lo"].iloc[i], bands["hi"].iloc[i]) == stats.stratified_bootstrap_ci(held, reps=300, seed=1)[1:]
    assert (bands["lo"] <= bands["iqm"]).iloc[1:].all() and (bands["iqm"] <= bands["hi"]).iloc[1:].all()


def test_every_label_has_its_own_fixed_colour():
    colours = [style.color(label) for label in style.LABEL_ORDER]
    assert len(set(colours)) == len(colours)
    assert set(colours) <= set(style.OKABE_ITO.values())
    assert style.group_colors(["mlp", "tree/linear"]) == {
        "mlp": style.LABEL_COLORS["mlp"],
        "tree/linear": style.LABEL_COLORS["tree/linear"],
    }
    assert style.labels_in_order(["mlp", "x", "tree/constant"]) == ["tree/constant", "mlp", "x"]


def test_experiment_groups_differ_in_colour_line_style_and_marker():
    okabe = style.OKABE_ITO
    styles = style.group_styles(["main", "a", "b", "c"])
    assert [s.color for s in styles.values()] == [
        okabe["blue"],
        okabe["orange"],
        okabe["bluish green"],
        okabe["reddish purple"],
    ]
    assert [s.linestyle for s in styles.values()] == ["-", "--", "-.", ":"]
    assert [s.marker for s in styles.values()] == ["o", "s", "^", "D"]
    # markers every 0.12 of the axes' diagonal, shifted so that those of 4 lines never coincide
    assert [s.markevery for s in styles.values()] == [(0.0, 0.12), (0.06, 0.12), (0.03, 0.12), (0.09, 0.12)]
    assert style.group_colors(["main", "a", "b", "c"]) == {g: s.color for g, s in styles.items()}
    assert styles["a"].line() == {"color": okabe["orange"], "linestyle": "--", "marker": "s", "markevery": (0.06, 0.12)}
    # no two neighbours in the palette (wrapping round) of one hue family
    pairs = {frozenset((okabe["orange"], okabe["vermillion"])), frozenset((okabe["blue"], okabe["sky blue"]))}
    palette = style.GROUP_PALETTE
    assert sorted(palette) == sorted(okabe.values())
    assert all(frozenset((palette[i - 1], palette[i])) not in pairs for i in range(len(palette)))
    # the first 40 groups differ in (colour, line style); the same order gives the same styles
    many = style.group_styles([f"e{i}" for i in range(41)])
    looks = [(s.color, s.linestyle) for s in many.values()]
    assert len(set(looks[:40])) == 40 and looks[40] == looks[0]
    offsets = [s.markevery[0] for s in many.values() if s.markevery]
    assert sorted(offsets[:8]) == [0.12 * k / 8 for k in range(8)]  # 8 groups: 8 evenly spread shifts
    assert style.group_styles(["main", "a", "b", "c"]) == styles
    # model labels keep their fixed colour and line style, without markers
    assert style.group_styles(["tree/linear", "mlp"]) == {
        "tree/linear": style.GroupStyle(style.LABEL_COLORS["tree/linear"], "-"),
        "mlp": style.GroupStyle(style.LABEL_COLORS["mlp"], "--"),
    }
    assert style.group_styles(["mlp"])["mlp"].line() == {"color": style.LABEL_COLORS["mlp"], "linestyle": "--"}


@pytest.fixture(scope="module")
def results(tmp_path_factory) -> Path:
    """results/ of 2 CartPole experiments (tree/linear and mlp, 2 seeds) and a missing run."""
    root = tmp_path_factory.mktemp("figures")
    expected = []
    for exp, model, seeds in (("tl", "tree", 2), ("mlp", "mlp", 2)):
        for seed in range(seeds):
            write_fake_run(
                root / "runs" / exp / f"seed{seed}",
                model=model,
                seed=seed,
                test=(400.0 + 50 * seed, 500.0),
                best=(10.0, 100.0 * (seed + 1), 50.0),
            )
            expected.append({"experiment": exp, "seed": seed, "path": str(root / "runs" / exp / f"seed{seed}")})
    expected.append(
        {
            "experiment": "tl",
            "seed": 2,
            "path": str(root / "runs" / "tl" / "seed2"),
            "slug": "CartPole-v1",
            "label": "tree/linear",
        }
    )
    write_aggregates(expected, root / "summary.csv", root / "curves.csv", root / "missing.csv")
    return root


def _draw(results: Path, kind: str, out: Path, slug: str | None = "CartPole-v1") -> tuple[Path, Path]:
    pdf, png = out / f"{kind}.pdf", out / f"{kind}.png"
    figures.make_figure(
        kind,
        results / "summary.csv",
        results / "curves.csv",
        results / "missing.csv",
        [pdf, png],
        slug=slug,
        options={"reps": 50, "dpi": 60},
    )
    return pdf, png


@pytest.mark.parametrize("kind", list(figures.FIGURES))
def test_every_figure_kind_writes_a_pdf_and_a_png(results, tmp_path, kind):
    pdf, png = _draw(results, kind, tmp_path, "CartPole-v1" if figures.FIGURES[kind].per_env else None)
    assert pdf.read_bytes()[:5] == b"%PDF-" and pdf.stat().st_size > 1000
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 1000


def test_figures_are_byte_identical_when_redrawn(results, tmp_path):
    first = _draw(results, "curves", tmp_path / "a")
    second = _draw(results, "curves", tmp_path / "b")
    assert first[0].read_bytes() == second[0].read_bytes()
    assert first[1].read_bytes() == second[1].read_bytes()


def test_learning_curves_use_the_label_colours_and_name_missing_runs(results):
    data = FigureData.read(results / "summary.csv", results / "missing.csv", results / "curves.csv")
    curves = data.curves
    with style.use():
        fig = learning_curves(data, "CartPole-v1", FigureOptions(grid_points=20, reps=50))
    assert [ax.get_ylabel() for ax in fig.axes] == ["best training return so far", "incumbent's validation return"]
    for ax in fig.axes:  # both panels: training and validation
        lines = {ln.get_label(): ln for ln in ax.get_lines()}
        assert lines["tree/linear (n=2)"].get_color() == style.LABEL_COLORS["tree/linear"]
        assert lines["mlp (n=2)"].get_color() == style.LABEL_COLORS["mlp"]
    # the validation panel's line is the IQM of the runs' incumbent_val, carried forward: at
    # the end of the grid it is the IQM of the runs' last incumbent_val
    tl = curves[(curves["slug"] == "CartPole-v1") & (curves["label"] == "tree/linear")]
    last = tl.sort_values("generation").groupby(["experiment", "seed"])["incumbent_val"].last()
    y = {ln.get_label(): ln for ln in fig.axes[1].get_lines()}["tree/linear (n=2)"].get_ydata()
    assert y[-1] == pytest.approx(stats.iqm(last))
    assert {ln.get_linestyle() for ln in fig.axes[0].get_lines() if ln.get_label().startswith("mlp")} == {"--"}
    notes = [t.get_text() for t in fig.texts if t.get_text() != fig.get_suptitle()]
    assert notes == ["Missing 1 runs (not drawn): tl/seed2."]


def _curve_lines(ax) -> dict:
    return {ln.get_label(): ln for ln in ax.get_lines() if (ln.get_gid() or "").startswith("curve:")}


def test_learning_curves_run_on_training_plus_validation_steps(results):
    data = FigureData.read(results / "summary.csv", results / "missing.csv", results / "curves.csv")
    with style.use():
        fig = learning_curves(data, "CartPole-v1", FigureOptions(grid_points=20, reps=50))
    assert [ax.get_xlabel() for ax in fig.axes] == [STEPS_LABEL] * 2
    assert STEPS_LABEL == "environment steps (training + validation)"
    # the grid ends at the longest run's training + validation steps, past its training steps
    curves = data.curves
    for ax in fig.axes:
        lines = _curve_lines(ax)
        assert sorted(lines) == ["mlp (n=2)", "tree/linear (n=2)"]
        x = lines["tree/linear (n=2)"].get_xdata()
        assert x[-1] == curves[STEPS].max() == 300 + 80 and x[-1] > curves["env_steps"].max()


def test_learning_curves_against_wall_time_are_a_registered_figure(results):
    kind = figures.FIGURES["curves_wall"]
    assert kind.per_env and kind.curves and kind.draw is learning_curves_wall
    assert figures.kind_of("curves_wall_CartPole-v1") is kind and figures.kind_of("curves_CartPole-v1").name == "curves"
    runs = figures.EnvRuns(trees=True, baselines=True, sweep=False)
    assert "curves_wall_CartPole-v1" in figures.figure_stems({"CartPole-v1": runs})
    stopped = "carried forward flat at its last value"
    # the shared explanation is said once, before the results; the captions stay short
    sentence = next(s + "." for s in figures.registry.CONVENTIONS.split(". ") if stopped in s)
    assert sentence == (
        "A run that stopped before the longest one (solved, or out of budget) is carried forward flat at its last value."
    )
    for name in ("curves", "curves_wall", "growth", "growthrules"):
        assert sentence not in figures.FIGURES[name].caption and sentence in figures.FIGURES[name].report, name
    assert max(len(k.caption) for k in figures.FIGURES.values()) < 320
    assert not any("max_nodes" in k.caption or "max_nodes" in k.report for k in figures.FIGURES.values())
    data = FigureData.read(results / "summary.csv", results / "missing.csv", results / "curves.csv")
    with style.use():
        fig = learning_curves_wall(data, "CartPole-v1", FigureOptions(grid_points=20, reps=50))
    assert [ax.get_xlabel() for ax in fig.axes] == ["wall-clock time (s)"] * 2
    assert "against wall-clock time" in fig.get_suptitle()
    for ax in fig.axes:
        lines = _curve_lines(ax)
        assert sorted(lines) == ["mlp (n=2)", "tree/linear (n=2)"]
        assert lines["tree/linear (n=2)"].get_xdata()[-1] == pytest.approx(data.curves[WALL].max())  # 0.3 s
    # the validation panel at the end of the grid: the IQM of the runs' last incumbent_val
    tl = data.curves[data.curves["label"] == "tree/linear"]
    last = tl.sort_values("generation").groupby(["experiment", "seed"])["incumbent_val"].last()
    assert _curve_lines(fig.axes[1])["tree/linear (n=2)"].get_ydata()[-1] == pytest.approx(stats.iqm(last))


def test_the_wall_axis_unit_follows_the_longest_run():
    assert [wall_unit(s) for s in (90.0, 120.0, 7199.0, 7200.0, float("nan"))] == [
        (1.0, "s"),
        (60.0, "min"),
        (60.0, "min"),
        (3600.0, "h"),
        (1.0, "s"),
    ]


def test_best_run_and_swept_columns():
    summary = pd.DataFrame(
        {
            "experiment": ["a", "a", "b", "c"],
            "seed": [0, 1, 0, 0],
            "slug": ["E"] * 4,
            "label": ["tree/linear", "tree/linear", "tree/linear", "mlp"],
            "test_mean": [1.0, 3.0, 3.0, 9.0],
            "popsize": [8, 8, 16, 8],
            "sigma0": [0.5] * 4,
        }
    )
    best = best_run(summary, "E", trees_only=True)
    assert (best["experiment"], best["seed"]) == ("a", 1)  # ties: first experiment, mlp excluded
    assert best_run(summary, "E")["experiment"] == "c"
    assert swept_columns(summary) == ["popsize"]
    assert group_column(summary) == "experiment"
    assert group_column(summary[summary["experiment"] != "b"]) == "label"


def test_tree_size_holds_from_the_start_of_each_generation():
    curves = pd.DataFrame(
        {"experiment": ["e"] * 4, "seed": [0, 0, 1, 1], "env_steps": [10, 20, 5, 9], "n_nodes": [1, 3, 1, 1]}
    )
    out = size_during_generations(curves, "env_steps")
    assert out["env_steps"].tolist() == [0, 10, 0, 5]  # generation 2 of seed 0 ran the 3-node tree from 10
    assert out["n_nodes"].tolist() == [1, 3, 1, 1]
    # the growth figures place it on training + validation steps
    out = size_during_generations(curves.assign(**{STEPS: [15, 30, 8, 12]}))
    assert out[STEPS].tolist() == [0, 15, 0, 8] and out["env_steps"].tolist() == [10, 20, 5, 9]


def test_growth_comparison_tells_overlapping_medians_apart(tmp_path):
    """Four experiments whose trees never grow: their medians lie on each other at 1 node,
    each with its own colour, line style and markers; a run that stopped early is carried
    forward in its group's median."""
    from tree_es.study.figures.curves import growth_variants

    expected = []
    runs = [("tl", "model", (100, 200, 300)), ("g1", "growth", (100, 200)), ("g2", "growth", (100, 200, 300))]
    runs.append(("g3", "growth", (100, 200, 300)))
    for name, role, steps in runs:
        folder = tmp_path / name / "seed0"
        write_fake_run(folder, steps=steps, nodes=(1,) * len(steps), best=(1.0,) * len(steps))
        expected.append(
            {"experiment": name, "seed": 0, "path": str(folder), "slug": "CartPole-v1", "label": "", "role": role}
        )
    write_aggregates(expected, tmp_path / "summary.csv", tmp_path / "curves.csv", tmp_path / "missing.csv")
    data = FigureData.read(tmp_path / "summary.csv", tmp_path / "missing.csv", tmp_path / "curves.csv")
    with style.use():
        fig = growth_variants(data, "CartPole-v1", FigureOptions(grid_points=20))
    medians = {ln.get_gid(): ln for ln in fig.axes[0].get_lines() if (ln.get_gid() or "").startswith("median:")}
    assert list(medians) == ["median:tl", "median:g1", "median:g2", "median:g3"]
    looks = [(ln.get_color(), ln.get_linestyle(), ln.get_marker(), ln.get_markevery()) for ln in medians.values()]
    # every row is a tree/linear variant: its colour, as in every other figure; told apart by style
    green = style.color("tree/linear")
    assert looks == [
        (green, "-", "o", (0.0, 0.12)),
        (green, "--", "s", (0.06, 0.12)),
        (green, "-.", "^", (0.03, 0.12)),
        (green, ":", "D", (0.09, 0.12)),
    ]
    for ln in medians.values():  # all at 1 node over the whole grid, g1 carried past its end
        assert ln.get_ydata().tolist() == [1.0] * 20
    # legends name the growth rule in words, never the experiment's code name; the real node limit
    names = [t.get_text() for t in fig.legends[0].get_texts()]
    assert names[0] == "grows from depth 1 on validation stalls (50 gen.), cold restarts (main), median"
    assert not any(n.split(" ")[0] in ("tl", "g1", "g2", "g3") for n in names)
    assert [ln.get_gid() for ln in fig.axes[0].get_lines() if (ln.get_gid() or "").startswith("node-limit")] == [
        "node-limit:15"
    ]
    import matplotlib.pyplot as plt

    plt.close(fig)


LANDER_FEATURES = ["x", "y", "vx", "vy", "angle", "angular_velocity", "left_leg", "right_leg"]
LANDER_ACTIONS = ["noop", "fire_left", "fire_main", "fire_right"]


def test_node_labels_write_every_term_to_two_digits_wrapped():
    from tree_es.functions import make_function
    from tree_es.tree import Node

    split = Node(make_function("linear", 8, 1, np.array([0.1, 1.83, 0, -3.47, 0.2, 0.3, 2.0, 0.05, -1.0])))
    split.left = split.right = Node(make_function("constant", 8, 4, np.array([0.0, 0.0, 1.0, 0.0])))
    assert node_label(split, LANDER_FEATURES, LANDER_ACTIONS, True) == (
        "0.10 x + 1.8 y - 3.5 vy + 0.20 angle\n    + 0.30 angular_velocity + 2.0 left_leg\n"
        "    + 0.050 right_leg - 1.0 > 0"
    )  # every nonzero term, none cut off
    assert node_label(split.left, LANDER_FEATURES, LANDER_ACTIONS, True) == "fire_main"
    rows = np.zeros((4, 9))
    rows[0, [1, 3, 8]] = [1.83, -3.47, 0.004]
    leaf = Node(make_function("linear", 8, 4, rows.ravel()))
    assert node_label(leaf, LANDER_FEATURES, LANDER_ACTIONS, True).split("\n")[:2] == [
        "argmax of",
        "noop: 1.8 y - 3.5 vy + 0.0040",
    ]
    box = Node(make_function("constant", 3, 1, np.array([-1.54])))
    assert node_label(box, ["a", "b", "c"], ["torque"], False) == "torque = -1.5"


@pytest.mark.parametrize("depth, leaf", [(1, "linear"), (2, "constant")])
def test_tree_diagram_boxes_never_overlap(depth, leaf):
    from tree_es.tree import Tree

    tree = Tree.complete(depth, 8, 4, leaf, np.random.default_rng(0), init_scale=3.0)
    visits = list(range(1000, 1000 + tree.n_nodes))
    with style.use():
        fig = tree_diagram(tree, LANDER_FEATURES, LANDER_ACTIONS, True, visits, "LunarLander-v3: best tree")
        fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    texts = fig.axes[0].texts
    boxes = [t.get_bbox_patch().get_window_extent(renderer) for t in texts if t.get_gid() == "tree-node"]
    counts = [t.get_window_extent(renderer) for t in texts if t.get_gid() == "tree-visits"]
    assert len(boxes) == len(counts) == tree.n_nodes
    shown = boxes + counts
    for i, a in enumerate(shown):
        assert fig.bbox.contains(a.x0, a.y0) and fig.bbox.contains(a.x1, a.y1)
        for b in shown[i + 1 :]:
            assert not a.overlaps(b)
    assert min(t.get_fontsize() for t in texts) >= 8
    edges = [t for t in texts if t.get_text() in ("yes", "no")]
    assert [t.get_text() for t in edges] == ["yes", "no"] * (tree.n_nodes // 2)
    assert all(y.get_position()[0] < n.get_position()[0] for y, n in zip(edges[::2], edges[1::2]))  # yes = left
    import matplotlib.pyplot as plt

    plt.close(fig)


def test_a_tree_too_big_for_its_rules_is_drawn_numbered_and_legible_at_print_size():
    import matplotlib.pyplot as plt

    from tree_es.study.figures.tree import MIN_PRINT_FONT, print_font
    from tree_es.tree import Tree

    # a walker-sized tree: 24 inputs, 4 actions, linear leaves, depth 3 (15 nodes)
    names, actions = [f"x{i}" for i in range(24)], ["hip1", "knee1", "hip2", "knee2"]
    tree = Tree.complete(3, 24, 4, "linear", np.random.default_rng(0), init_scale=3.0)
    with style.use():
        fig = tree_diagram(tree, names, actions, False, list(range(1, 16)), "walker", ids=list(range(100, 115)))
    assert print_font(fig) >= MIN_PRINT_FONT
    labels = [t.get_text() for t in fig.axes[0].texts if t.get_gid() == "tree-node"]
    assert labels[:2] == ["split 100", "split 101"] and labels[3] == "leaf 103"
    plt.close(fig)
    small = Tree.complete(1, 8, 4, "constant", np.random.default_rng(0), init_scale=3.0)
    with style.use():
        fig = tree_diagram(small, LANDER_FEATURES, LANDER_ACTIONS, True, None, "lander")
    assert print_font(fig) >= MIN_PRINT_FONT and "split" not in fig.axes[0].texts[0].get_text()
    plt.close(fig)


def test_tied_scores_pick_one_run_in_figure_text_and_rollout(tmp_path):
    """CartPole's capped 500s tie often: the tree figure, the chapter's macros and the rollout
    all take tree_es.study.aggregate.best_run's choice (first experiment of the table among
    the best, then the lowest seed), not each a rule of its own."""
    from tree_es.study import rollout
    from tree_es.study.paper import data, numbers

    expected = []
    # table order: mlp, tl, tc; every run scores 500 but tc/seed0 and tl/seed0 (480)
    for exp, model, leaf, seeds in (
        ("mlp", "mlp", "linear", (0,)),
        ("tl", "tree", "linear", (0, 1)),
        ("tc", "tree", "constant", (0, 1)),
    ):
        for seed in seeds:
            test = (480.0, 480.0) if seed == 0 and exp != "mlp" else (500.0, 500.0)
            write_fake_run(tmp_path / exp / f"seed{seed}", model=model, leaf=leaf, seed=seed, test=test)
            expected.append({"experiment": exp, "seed": seed, "path": str(tmp_path / exp / f"seed{seed}")})
    summary, _, _ = write_aggregates(expected, tmp_path / "summary.csv", tmp_path / "curves.csv", tmp_path / "m.csv")
    # the old chapter rule (highest score, then lowest seed) took mlp/seed0; the old figure
    # rule (trees only) and the rollout disagreed with it: now one rule, two questions
    assert (best_run(summary, "CartPole-v1")[["experiment", "seed"]].tolist()) == ["mlp", 0]
    shown = ("tl", 1)  # the best tree run: tl comes before tc in the table
    with style.use():
        fig = figures.draw("tree", FigureData(summary), "CartPole-v1", FigureOptions())
    assert f"{shown[0]} seed {shown[1]}" in fig.axes[0].get_title()
    facts = {"CartPole-v1": data.EnvFacts("discrete", 4, 2)}
    macros = numbers.compute_numbers(summary, {}, {}, facts, reps=20)
    assert (macros["ShownRunLabelCartPoleVOne"], macros["ShownRunSeedCartPoleVOne"]) == (r"\textsf{tree/linear}", "1")
    assert (macros["BestTestLabelCartPoleVOne"], macros["BestTestSeedCartPoleVOne"]) == (r"\textsf{mlp}", "0")
    row = rollout.best_runs(summary).loc["CartPole-v1"]
    assert (row["experiment"], int(row["seed"])) == shown


def test_compare_prints_the_table_and_draws_curves_and_scores_of_any_run_folders(results, tmp_path, capsys):
    from tree_es.cli import main

    folders = sorted(str(p) for p in (results / "runs").glob("*/seed*"))
    assert main(["compare", *folders, "--out", str(tmp_path / "cmp"), "--reps", "20", "--grid-points", "20"]) == 0
    out = capsys.readouterr().out
    summary = pd.read_csv(results / "summary.csv")
    tl = summary[summary["label"] == "tree/linear"]
    row = f"| tree/linear | 2 | {int(tl['solved'].sum())}/2 | {tl['test_mean'].mean():.1f} ± {tl['test_mean'].std():.1f} |"
    assert row in out and "4 readable runs of the 4 folders given." in out
    for kind in ("curves", "scores"):
        for ext in ("pdf", "png"):
            assert (tmp_path / "cmp" / f"{kind}_CartPole-v1.{ext}").stat().st_size > 1000
    assert main(["compare", str(tmp_path / "nothing")]) == 2


def test_across_figure_draws_one_profile_and_one_iqm_point_per_label(results):
    data = FigureData.read(results / "summary.csv", results / "missing.csv")
    data.anchors = {"CartPole-v1": 425.0}  # random 425 .. threshold 475: 450 is 0.5, 475 is 1
    with style.use():
        fig = figures.draw("across", data, None, FigureOptions(reps=30))
    left, right = fig.axes
    assert [t.get_text() for t in left.get_yticklabels()] == ["tree/linear", "mlp"]
    profiles = [ln for ln in right.get_lines() if (ln.get_gid() or "").startswith("profile:")]
    assert [ln.get_label() for ln in profiles] == ["tree/linear", "mlp"]
    assert [ln.get_color() for ln in profiles] == [style.color("tree/linear"), style.color("mlp")]
    # each label has a run at 450 (0.5) and one at 475 (1): at tau = 0 both are above the random policy
    mlp = profiles[1]
    assert mlp.get_ydata()[0] == 1.0 and mlp.get_linestyle() == "--"
    # the legend sits outside the axes, clear of the data
    assert right.get_legend().get_bbox_to_anchor().x0 >= right.get_window_extent().x1 - 1


def test_across_figure_leaves_out_the_sanity_checks(results):
    data = FigureData.read(results / "summary.csv", results / "missing.csv")
    data.anchors = {"CartPole-v1": 425.0}
    with style.use():
        fig = figures.draw("across", data, None, FigureOptions(reps=30, sanity_checks=("CartPole-v1",)))
    assert [t.get_text() for t in fig.axes[0].get_yticklabels()] == []


def test_score_boxes_show_one_point_per_run_and_the_iqm(results):
    data = FigureData.read(results / "summary.csv", results / "missing.csv")
    with style.use():
        fig = figures.draw("scores", data, "CartPole-v1", FigureOptions())
    ax = fig.axes[0]
    points = [c for c in ax.collections if len(c.get_offsets()) and c.get_label() != "IQM"]
    tl = data.summary[data.summary["label"] == "tree/linear"]["test_mean"]
    assert sorted(points[0].get_offsets()[:, 1]) == sorted(tl)
    assert [t.get_text() for t in ax.get_xticklabels()] == ["tree/linear", "mlp"]


def test_the_tree_figure_names_a_single_leaf_as_such():
    from tree_es.study.figures.tree import node_count

    assert [node_count(n) for n in (1, 3, 15)] == ["1 node: a single leaf, no split", "3 nodes", "15 nodes"]


def test_the_legend_goes_under_the_panels_clear_of_the_data():
    import matplotlib.pyplot as plt

    from tree_es.study.figures.common import legend

    for n in (1, 7):
        fig, ax = plt.subplots()
        for i in range(n):
            ax.plot([0, 1], [i, i], label=f"variant {i}")
        legend(fig, ax)
        assert ax.get_legend() is None and len(fig.legends) == 1
        assert [t.get_text() for t in fig.legends[0].get_texts()] == [f"variant {i}" for i in range(n)]
        plt.close(fig)


def test_a_threshold_far_from_the_data_is_named_and_the_axis_fits_the_data():
    import matplotlib.pyplot as plt

    from tree_es.study.figures.common import threshold

    fig, ax = plt.subplots()
    ax.plot([0, 1], [-100.0, -10.0])  # hardcore walker runs against a threshold of 300
    threshold(ax, 300.0)
    fig.canvas.draw()
    assert ax.get_ylim()[1] < 100
    assert [t.get_text() for t in ax.texts] == ["solve threshold 300 (above the axis)"]
    near, ax2 = plt.subplots()
    ax2.plot([0, 1], [100.0, 280.0])
    threshold(ax2, 300.0)
    assert [ln.get_label() for ln in ax2.get_lines()][-1] == "solve threshold" and not ax2.texts
    plt.close(fig)
    plt.close(near)


def test_boxes_need_five_runs_and_zero_width_intervals_still_show(results):
    from tree_es.study.figures.scores import MIN_BOX, POI_MIN_WIDTH

    data = FigureData.read(results / "summary.csv", results / "missing.csv")
    with style.use():
        fig = figures.draw("scores", data, "CartPole-v1", FigureOptions())
    assert MIN_BOX == 5 and not fig.axes[0].patches  # 2 runs per label: points, no box
    with style.use():
        fig = figures.draw("poi", data, "CartPole-v1", FigureOptions(reps=30))
    bars = [c for c in fig.axes[0].collections if c.get_segments()]
    widths = [abs(seg[1][0] - seg[0][0]) for c in bars for seg in c.get_segments() if seg[0][1] == seg[1][1]]
    assert widths and min(widths) >= POI_MIN_WIDTH - 1e-9
