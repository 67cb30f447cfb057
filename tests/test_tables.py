"""tree_es.study.tables: every number of the results tables checked against summary.csv."""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd
import pytest
from scipy.stats import trim_mean
from test_aggregate import ROOT, write_fake_run

from tree_es import config
from tree_es.experiments import load_experiments
from tree_es.study import latex, tables
from tree_es.study.aggregate import write_aggregates
from tree_es.study.latex import tex_escape
from tree_es.study.paper import setup_prose
from tree_es.study.tables.hyperparameters import _hyper_value


@pytest.fixture(scope="module")
def results(tmp_path_factory) -> Path:
    """CartPole tree/linear (3 seeds, one missing), mlp (2 seeds); Pendulum linear (1 seed)."""
    root = tmp_path_factory.mktemp("tables")
    runs = [
        ("tl", 0, dict(test=(500.0, 490.0), steps_to_solve=1000, wall_s=30.0)),
        ("tl", 1, dict(test=(300.0, 310.0), wall_s=50.0, nodes=(1, 3, 7))),
        ("tl", 2, dict(test=(480.0, 480.0), steps_to_solve=3000, wall_s=40.0)),
        ("mlp", 0, dict(model="mlp", test=(100.0, 120.0), wall_s=200.0)),
        ("mlp", 1, dict(model="mlp", test=(140.0, 160.0), wall_s=400.0)),
        (
            "pend",
            0,
            dict(
                env="Pendulum-v1",
                model="linear",
                test=(-300.0, -100.0),
                threshold=-200.0,
                steps_to_solve=5_000_000,
                wall_s=9000.0,
            ),
        ),
    ]
    expected = []
    for exp, seed, kw in runs:
        write_fake_run(root / "runs" / exp / f"seed{seed}", seed=seed, **kw)
        expected.append({"experiment": exp, "seed": seed, "path": str(root / "runs" / exp / f"seed{seed}")})
    expected.append(
        {
            "experiment": "tl",
            "seed": 3,
            "path": str(root / "runs" / "tl" / "seed3"),
            "slug": "CartPole-v1",
            "label": "tree/linear",
        }
    )
    write_aggregates(expected, root / "summary.csv", root / "curves.csv", root / "missing.csv")
    return root


def _frames(results: Path) -> tuple[pd.DataFrame, pd.DataFrame]:
    return pd.read_csv(results / "summary.csv"), pd.read_csv(results / "missing.csv")


def test_numbers_match_the_summary(results):
    summary, missing = _frames(results)
    numbers = tables.results_numbers(summary, missing).set_index(["slug", "group"])
    assert list(numbers.index) == [("CartPole-v1", "tree/linear"), ("CartPole-v1", "mlp"), ("Pendulum-v1", "linear")]
    for (slug, label), row in numbers.iterrows():
        runs = summary[(summary["slug"] == slug) & (summary["label"] == label)]
        assert row["runs"] == len(runs)
        assert row["solved"] == int(runs["solved"].sum())
        assert row["test_mean"] == pytest.approx(runs["test_mean"].mean())
        assert row["test_std"] == pytest.approx(runs["test_mean"].std(ddof=1)) or len(runs) == 1
        assert row["nodes"] == runs["n_nodes"].median() and row["weights"] == runs["n_weights"].median()
        assert row["wall_s"] == runs["wall_s"].median()
        assert row["train_steps"] == runs["env_steps"].median() and row["val_steps"] == runs["val_env_steps"].median()
        solved_steps = runs.loc[runs["solved"], "train_val_steps_to_solve"].dropna()
        assert (row["steps_to_solve"] == solved_steps.median()) or (
            solved_steps.empty and math.isnan(row["steps_to_solve"])
        )
    tl = numbers.loc[("CartPole-v1", "tree/linear")]
    assert (tl["runs"], tl["expected"], tl["solved"]) == (3, 4, 2)
    assert tl["test_mean"] == pytest.approx((495 + 305 + 480) / 3)
    # training steps to solve 1000 and 3000, plus the 2 x 40 validation steps of each run
    assert tl["steps_to_solve"] == 2080.0 and tl["wall_s"] == 40.0 and tl["nodes"] == 3.0
    assert (tl["train_steps"], tl["val_steps"]) == (300.0, 80.0)
    pend = numbers.loc[("Pendulum-v1", "linear")]
    assert (pend["runs"], pend["expected"], pend["solved"]) == (1, 1, 1) and math.isnan(pend["test_std"])


def test_latex_rows_show_the_numbers(results):
    summary, missing = _frames(results)
    numbers = tables.results_numbers(summary, missing)
    tex = tables.results_latex(numbers, missing, "CartPole-v1")
    for needle in (
        r"\toprule",
        r"\midrule",
        r"\bottomrule",
        r"\caption{\texttt{CartPole-v1}: results per model.}",
        r"\label{tab:results-CartPole-v1}",
    ):
        assert needle in tex
    assert "Steps (train + val) & Steps to solve (train + val)" in tex
    assert r"tree/linear & 3 of 4 & 2/3 & 426.7 $\pm$ 105.6 & 300 + 80 & 2.1k & 3 & 25 & 40 s \\" in tex
    assert r"mlp & 2 & 0/2 & 130.0 $\pm$ 28.3 & 300 + 80 & -- & 18 & 114 & 5.0 min \\" in tex  # 200 s, 400 s
    assert "Steps to solve: median over the solved runs of the env steps, training plus validation" in tex
    assert "Missing runs (not counted): tl/seed3." in tex
    whole = tables.results_latex(numbers, missing)
    assert r"Pendulum-v1 & linear & 1 & 1/1 & -200.0 & 300 + 80 & 5M & 1 & 4 & 2.5 h \\" in whole
    assert whole.count(r"\midrule") == 2  # header rule + one between the two environments


def test_markdown_has_the_same_rows(results):
    summary, missing = _frames(results)
    md = tables.results_markdown(tables.results_numbers(summary, missing), missing)
    assert "## CartPole-v1" in md and "## Pendulum-v1" in md
    assert "| Model | Runs | Solved | Test return | Steps (train + val) | Steps to solve (train + val) |" in md
    assert "| tree/linear | 3 of 4 | 2/3 | 426.7 ± 105.6 | 300 + 80 | 2.1k | 3 | 25 | 40 s |" in md
    assert "Missing runs (not counted): tl/seed3." in md


def test_formatting_helpers():
    assert [latex.cell_steps(x) for x in (950, 12_000, 1_500_000, 2e7, math.nan)] == ["950", "12k", "1.5M", "20M", "--"]
    assert [latex.cell_wall(x) for x in (35, 252, 4680, math.nan)] == ["35 s", "4.2 min", "1.3 h", "--"]
    assert latex.tex_escape("tree_es 50% & {x}") == r"tree\_es 50\% \& \{x\}"


def test_steps_to_solve_counts_only_solved_runs(tmp_path):
    # seed 1 reached the threshold on validation (steps_to_solve set) but not on the test
    # episodes: the table, like the chapter's text, leaves it out of the median
    expected = []
    for seed, test, steps in ((0, (500.0, 500.0), 1000), (1, (300.0, 300.0), 9000), (2, (490.0, 480.0), 3000)):
        write_fake_run(tmp_path / f"s{seed}", seed=seed, test=test, steps_to_solve=steps)
        expected.append({"experiment": "tl", "seed": seed, "path": str(tmp_path / f"s{seed}")})
    summary, _, missing = write_aggregates(expected, tmp_path / "s.csv", tmp_path / "c.csv", tmp_path / "m.csv")
    assert summary["solved"].tolist() == [True, False, True]
    row = tables.results_numbers(summary, missing).iloc[0]
    assert row["steps_to_solve"] == 2080.0  # median of 1000 and 3000 (+ 80 validation), not of 1000, 9000, 3000


def _rows(tex: str) -> list[list[str]]:
    """The body rows of a booktabs tabular, as cells."""
    body = tex.split(r"\midrule", 1)[1].split(r"\bottomrule", 1)[0]
    return [
        [c.strip() for c in line.removesuffix(r"\\").split("&")]
        for line in body.strip().splitlines()
        if line.strip() != r"\midrule"
    ]


def test_written_table_cells_equal_the_summary(results, tmp_path):
    experiments = load_experiments(ROOT / "config" / "experiments_test.tsv", check_envs=False)
    outputs = {k: tmp_path / f"{k}.tex" for k in tables.TABLES}
    outputs["markdown"] = tmp_path / "summary.md"
    per_env = {"CartPole-v1": tmp_path / "cartpole.tex"}
    tables.write_tables(
        results / "summary.csv", results / "missing.csv", experiments, "t.tsv", outputs, per_env, reps=50
    )
    summary = pd.read_csv(results / "summary.csv")
    rows = _rows(per_env["CartPole-v1"].read_text())
    assert [r[0] for r in rows] == ["tree/linear", "mlp"]
    for cells in rows:
        runs = summary[(summary["slug"] == "CartPole-v1") & (summary["label"] == cells[0])]
        assert cells[1].split(" of ")[0] == str(len(runs))
        assert cells[2] == f"{int(runs['solved'].sum())}/{len(runs)}"
        assert cells[3] == rf"{runs['test_mean'].mean():.1f} $\pm$ {runs['test_mean'].std(ddof=1):.1f}"
        train, val = runs["env_steps"].median(), runs["val_env_steps"].median()
        assert cells[4] == f"{latex.cell_steps(train)} + {latex.cell_steps(val)}"
        solved = runs.loc[runs["solved"], "train_val_steps_to_solve"]
        assert cells[5] == latex.cell_steps(solved.median() if len(solved) else math.nan)
        assert cells[6] == f"{runs['n_nodes'].median():.0f}" and cells[7] == f"{runs['n_weights'].median():.0f}"
    stats_rows = _rows(outputs["stats"].read_text())
    for cells in stats_rows:
        runs = summary[summary["label"] == cells[1]]
        if cells[0]:
            env = cells[0]
        runs = runs[runs["env"] == env]
        assert cells[2] == str(len(runs)) and cells[3] == f"{runs['test_mean'].median():.1f}"
        assert cells[4] == f"{trim_mean(runs['test_mean'], 0.25):.1f}"


def test_an_env_with_many_experiments_continues_in_a_second_block():
    walker = [
        e
        for path in ("walker.tsv", "growth_walker.tsv")
        for e in load_experiments(ROOT / "config" / path, check_envs=False)
        if e.config.env_kwargs == {}
    ]
    assert len(walker) == 8  # five models and three growth variants on the normal terrain
    tex = tables.hyperparameter_latex(walker, "config/walker.tsv, config/growth_walker.tsv")
    assert r"\begin{longtable}{@{}lrrrrr@{}}" in tex
    assert tex.count(r"\texttt{BipedalWalker-v3} (continued)") == 1
    assert r"(\texttt{config/walker.tsv}, \texttt{config/growth\_walker.tsv})" in tex
    for e in walker:
        assert tex.count(rf"\rotatebox{{70}}{{{tex_escape(e.name)}}}") == 1


def test_hyperparameter_table_lists_the_config_in_force():
    experiments = load_experiments(ROOT / "config" / "experiments.tsv", check_envs=False)
    tex = tables.hyperparameter_latex(experiments, "config/experiments.tsv")
    for e in experiments:
        name = tex_escape(e.name)
        assert any(cell in tex for cell in (f" & {name}", f"{name} & ", f"\\rotatebox{{70}}{{{name}}}"))
    assert r"\label{tab:hyperparameters}" in tex and "max\\_env\\_steps & " in tex
    assert r"\texttt{backend} = envpool" in tex  # constant over the table: in the note
    assert r"\begin{longtable}{@{}lrrrr@{}}" in tex  # a column per experiment of the widest env (CartPole, 4)
    sweep = load_experiments(ROOT / "config" / "sweep.tsv", check_envs=False)
    rows = [r.split(" & ")[0] for r in tables.hyperparameter_latex(sweep, "config/sweep.tsv").splitlines()]
    assert {"popsize", "sigma0", "patience"} <= set(rows)  # what varies: one row each


def test_hyperparameter_zeros_are_named():
    experiments = load_experiments(ROOT / "config" / "experiments_test.tsv", check_envs=False)
    tex = tables.hyperparameter_latex(experiments, "config/experiments_test.tsv")
    # nsteps 0, max_generations 0 and growth_sigma 0 mean: the env's limit, no limit, sigma0
    assert r"\texttt{nsteps} = env limit" in tex and r"\texttt{max\_generations} = none" in tex
    assert r"\texttt{growth\_sigma} = sigma0" in tex and "env limit: the environment's own time limit" in tex
    specs = config.specs()
    assert _hyper_value(specs["popsize"], 0) == "pycma default" and _hyper_value(specs["popsize"], 40) == "40"
    assert _hyper_value(specs["init_depth"], 0) == "0 (one leaf)"
    assert _hyper_value(specs["init_depth"], 1) == "1"
    assert _hyper_value(specs["solve_threshold"], None) == "spec"  # JSON's null for nan
    assert _hyper_value(specs["solve_threshold"], 475.0) == "475"


def test_special_values_are_written_as_their_field_declares() -> None:
    # each special value is declared once, on its field: the table's cell, the chapter's words
    # and the error message (for values outside the bounds) all read it there
    specs = config.specs()
    for spec in specs.values():
        for v, sp in spec.special.items():
            if sp.cell:
                assert _hyper_value(spec, v) == sp.cell
            assert (sp.meaning in spec.allowed()) == (not spec._plain_ok(v)), spec.name
    assert [_hyper_value(specs[k], 0) for k in ("nsteps", "max_generations", "growth_sigma")] == [
        "env limit",
        "none",
        "sigma0",
    ]
    assert _hyper_value(specs["restart_patience"], 0) == "0"  # no cell word: the value itself
    assert _hyper_value(specs["fall_penalty"], None) == "env's own"  # nan, as to_dict writes it
    assert _hyper_value(specs["fall_penalty"], -10.0) == "-10"
    frame = pd.DataFrame({"popsize": [0, 40]})
    assert setup_prose.config_phrase(frame, "popsize", "int") == specs["popsize"].special[0].prose + " or 40"


def test_stats_tables(results):
    summary, missing = _frames(results)
    iqm = tables.stats_latex(summary, missing, reps=100)
    assert r"CartPole-v1 & tree/linear & 3 & 480.0 & " in iqm  # median of 495, 305, 480
    poi = tables.improvement_latex(summary, missing, reps=100)
    assert r"CartPole-v1 & tree/linear & mlp & 3/2 & 1.00 & [1.00, 1.00] \\" in poi


def test_write_tables_writes_every_file(results, tmp_path):
    experiments = load_experiments(ROOT / "config" / "experiments_test.tsv", check_envs=False)
    outputs = {k: tmp_path / f"{k}.tex" for k in tables.TABLES}
    outputs["markdown"] = tmp_path / "summary.md"
    per_env = {"CartPole-v1": tmp_path / "results_CartPole-v1.tex", "Pendulum-v1": tmp_path / "results_Pendulum-v1.tex"}
    tables.write_tables(
        results / "summary.csv",
        results / "missing.csv",
        experiments,
        "config/experiments_test.tsv",
        outputs,
        per_env,
        reps=50,
    )
    for path in [*outputs.values(), *per_env.values()]:
        assert path.stat().st_size > 100, path


def test_missing_run_names_are_escaped_for_latex() -> None:
    import pandas as pd

    from tree_es.study.tables import missing_text

    missing = pd.DataFrame({"experiment": ["lander_tree_linear"], "seed": [2], "slug": ["LunarLander-v3"]})
    assert (
        missing_text(missing, "LunarLander-v3", tex=True) == r"Missing runs (not counted): lander\_tree\_linear/seed2."
    )
    assert missing_text(missing, "LunarLander-v3") == "Missing runs (not counted): lander_tree_linear/seed2."


def test_primary_table_rows_are_the_registered_tests(results):
    from tree_es.study import primary, significance

    summary, _ = _frames(results)
    family = primary.parse_family(
        {
            "comparisons": [
                {
                    "name": "cartpole",
                    "registered": True,
                    "env": "CartPole-v1",
                    "tree": "tl",
                    "baseline": "mlp",
                    "statistic": "mean",
                    "alternative": "two-sided",
                    "reason": "either direction is a finding",
                    "seeds": 3,
                }
            ]
        }
    )
    tex = tables.primary_latex(summary, family)
    # tree/linear (3 runs) against mlp (2 runs); the only registered comparison, so Holm = p
    test = significance.permutation_test(
        summary.loc[summary["label"] == "tree/linear", "test_mean"],
        summary.loc[summary["label"] == "mlp", "test_mean"],
        "two-sided",
    )
    row = _rows(tex)[0]
    assert row[:5] == ["CartPole-v1", "tl vs mlp", "mean", "two-sided", "3/2 (3)"]
    assert row[6] == row[7] == f"{test.p:.3g}"
    assert row[8] == "0.1 / 0.1" and row[9] == "unreachable"  # 3 vs 2 two-sided: at best 1/10
    assert r"\label{tab:primary}" in tex


def test_primary_table_says_when_nothing_is_registered(results):
    import dataclasses

    from tree_es.study import primary

    summary, _ = _frames(results)
    shipped = primary.load_family(ROOT / "config" / "primary.yaml")  # its four tasks, none fixed
    unfixed = tuple(dataclasses.replace(c, registered=False) for c in shipped.comparisons)
    tex = tables.primary_latex(summary, dataclasses.replace(shipped, comparisons=unfixed))
    assert "The primary family is not yet registered" in tex and "lists 4 comparisons, none fixed" in tex
    assert r"\begin{tabular}" not in tex and r"\label{tab:primary}" in tex


def test_aggregate_table_pools_scores_on_fixed_anchors(results):
    from tree_es.study import stats

    summary, missing = _frames(results)
    anchors = {"CartPole-v1": 20.0}  # Pendulum has no anchor: it is not pooled
    tex = tables.aggregate_latex(summary, missing, anchors, reps=50)
    rows = {r[0]: r for r in _rows(tex)}
    assert list(rows) == ["tree/linear", "mlp"]  # the thesis's order; linear ran on Pendulum only
    assert "Left out, for want of runs on every pooled environment: linear." in tex
    # mlp's 110 and 150 on CartPole's scale, random 20 .. threshold 475
    assert rows["mlp"][1:3] == ["2", f"{stats.iqm([90 / 455, 130 / 455]):.2f}"]
    assert r"Environments pooled (\texttt{CartPole-v1})" in tex
    checked = tables.aggregate_latex(summary, missing, anchors, exclude=["CartPole-v1"], reps=50)
    assert "No environment has a random-policy anchor" in checked and "Sanity checks left out" in checked
