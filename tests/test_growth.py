"""Growth in the study (issue 13.2) and the study side of shipped tables (issue 11.5).

Rows with role growth reach only their env's growth comparison (table, figure, macros);
every env with trees says how often they grew; growth figures are left out where no run
grew; envs of missing.csv without any run are named. Exact values throughout.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest
from test_aggregate import write_fake_run

from tree_es.config import ConfigError
from tree_es.experiments import load_experiments
from tree_es.study import growth, tables
from tree_es.study.aggregate import best_run, growth_runs, main_runs, write_aggregates
from tree_es.study.figures import FigureData, env_runs, figure_stems
from tree_es.study.paper import numbers, sections
from tree_es.study.paper.growth_prose import growth_reading

# (experiment, role, config, nodes per generation, test returns) on CartPole-v1, seeds 100 and 101
RUNS = [
    ("tl", "model", {}, (1, 1, 1), (400.0, 420.0)),
    ("lin", "model", {"model": "linear"}, (1, 1, 1), (300.0, 300.0)),
    ("tl_thesis", "growth", {"growth": "random", "init_depth": 0, "patience": 20}, (1, 3, 5), (500.0, 500.0)),
]


@pytest.fixture(scope="module")
def results(tmp_path_factory) -> tuple[Path, pd.DataFrame, pd.DataFrame]:
    root = tmp_path_factory.mktemp("growth")
    expected = []
    for name, role, config, nodes, test in RUNS:
        for seed in (100, 101):
            folder = root / "runs" / name / f"seed{seed}"
            write_fake_run(folder, seed=seed, nodes=nodes, test=test, **config)
            expected.append(
                {
                    "experiment": name,
                    "seed": seed,
                    "path": str(folder),
                    "slug": "CartPole-v1",
                    "label": "",
                    "role": role,
                }
            )
    expected.append(
        {
            "experiment": "walk",
            "seed": 100,
            "path": str(root / "runs/walk/seed100"),
            "slug": "BipedalWalker-v3",
            "label": "linear",
            "role": "model",
        }
    )
    summary, _, missing = write_aggregates(expected, root / "summary.csv", root / "curves.csv", root / "missing.csv")
    return root, summary, missing


def test_role_column_is_parsed_and_checked(tmp_path):
    path = tmp_path / "t.tsv"
    path.write_text("experiment\tenv\tmodel\tseeds\trole\na\tCartPole-v1\ttree\t1\t\nb\tCartPole-v1\ttree\t1\tgrowth\n")
    assert [e.role for e in load_experiments(path)] == ["model", "growth"]
    path.write_text("experiment\tenv\tmodel\tseeds\trole\na\tCartPole-v1\ttree\t1\tvariant\n")
    with pytest.raises(
        ConfigError,
        match=r"line 2 \(experiment 'a'\), column role: 'variant' is not allowed; "
        r"expected one of model, growth",
    ):
        load_experiments(path)


def test_summary_and_missing_carry_the_role(results):
    _, summary, missing = results
    assert summary[["experiment", "role"]].drop_duplicates().values.tolist() == [
        ["tl", "model"],
        ["lin", "model"],
        ["tl_thesis", "growth"],
    ]
    assert missing[["experiment", "role"]].values.tolist() == [["walk", "model"]]
    assert list(main_runs(summary)["experiment"].unique()) == ["tl", "lin"]
    assert list(growth_runs(summary, "CartPole-v1")["experiment"].unique()) == ["tl", "tl_thesis"]
    # the best run is of the comparison, although the growth variant scored higher
    assert (best_run(summary, "CartPole-v1")["experiment"], best_run(summary)["seed"]) == ("tl", 100)


def test_growth_counts_and_numbers(results):
    _, summary, _ = results
    counts = growth.growth_counts(summary)
    assert counts[["slug", "label", "runs", "grew", "growths"]].values.tolist() == [
        ["CartPole-v1", "tree/linear", 2, 0, 0]
    ]
    table = growth.growth_numbers(summary, "CartPole-v1", reps=50)
    assert table[
        ["experiment", "role", "runs", "growths_mean", "growths_min", "growths_max", "nodes", "iqm"]
    ].values.tolist() == [["tl", "model", 2, 0.0, 0, 0, 1.0, 410.0], ["tl_thesis", "growth", 2, 2.0, 2, 2, 3.0, 500.0]]
    assert table["rule"].tolist() == [
        "random from depth 1, on validation stagnation, patience 50, cold restart, at most 15 nodes",
        "random from depth 0, on validation stagnation, patience 20, cold restart, at most 15 nodes",
    ]
    assert growth.growth_rule({"growth": "off", "init_depth": 2.0}) == "fixed depth 2"
    assert growth.grew_text(5, 0) == "0 of 5 runs grew" and growth.grew_text(1, 1) == "the one run grew"


def test_tables_leave_growth_rows_to_the_growth_comparison(results, tmp_path):
    root, _, _ = results
    names = {k: tmp_path / f"{k}.tex" for k in (*tables.TABLES, "markdown")}
    tables.write_tables(
        root / "summary.csv",
        root / "missing.csv",
        load_experiments(Path(__file__).parents[1] / "config/experiments_test.tsv", check_envs=False),
        "t.tsv",
        names,
        {"CartPole-v1": tmp_path / "results_CartPole-v1.tex"},
        reps=50,
        growth_tables={"CartPole-v1": tmp_path / "growth_CartPole-v1.tex"},
    )
    for name in ("results", "stats", "primary", "aggregate", "poi"):
        assert "tl_thesis" not in names[name].read_text() and r"tl\_thesis" not in names[name].read_text(), name
    assert "tree/linear & 2 & 0/2 & 410.0" in (tmp_path / "results_CartPole-v1.tex").read_text()
    text = (tmp_path / "growth_CartPole-v1.tex").read_text()
    assert (
        r"tl\_\allowbreak{}thesis & random from depth 0, on validation stagnation, patience 20, cold restart, at most 15 "
        r"nodes & 2 & 2.0 (2--2) & 3 & 500.0 [500.0, 500.0] & 380 \\"  # 300 training + 80 validation steps
    ) in text
    assert r"tl (main) & random from depth 1" in text
    assert r"CartPole-v1 & tree/linear & 0 of 2 & 0 \\" in names["growth_counts"].read_text()


def test_growth_comparison_terms_are_said_as_they_are(results):
    root, summary, _ = results
    frame = summary.copy()
    assert growth.equal_terms(growth.comparison_runs(frame, "CartPole-v1")) == (True, True)
    assert growth.same_runs(growth.comparison_runs(frame, "CartPole-v1")) == {}
    # a main row of more seeds is cut to the variants' seeds
    extra = frame[frame["experiment"] == "tl"].assign(seed=lambda x: x["seed"] + 10)
    more = pd.concat([frame, extra], ignore_index=True)
    cut = growth.comparison_runs(more, "CartPole-v1")
    assert sorted(cut[cut["experiment"] == "tl"]["seed"]) == sorted(frame[frame["experiment"] == "tl"]["seed"])
    # a variant with the main row's settings repeats its runs: named, and the table says so
    same = frame.copy()
    for col in ("test_mean", "env_steps", "generations"):
        main = same[same["experiment"] == "tl"].set_index("seed")[col]
        rows = same["experiment"] == "tl_thesis"
        same.loc[rows, col] = same.loc[rows, "seed"].map(main).to_numpy()
    assert growth.same_runs(growth.comparison_runs(same, "CartPole-v1")) == {"tl_thesis": "tl"}
    bigger = same.copy()
    bigger.loc[bigger["experiment"] == "tl_thesis", "max_env_steps"] = 10**9
    assert growth.equal_terms(growth.comparison_runs(bigger, "CartPole-v1")) == (False, True)
    tex = tables.growth_latex(bigger, pd.DataFrame(columns=["slug", "experiment", "seed"]), "CartPole-v1", reps=20)
    assert "growth comparison on the same seeds, at different budgets." in tex and "equal budgets" not in tex
    assert r"tl\_\allowbreak{}thesis (the runs of tl)" in tex
    m = numbers.compute_numbers(same, hardware={}, software={}, reps=20)
    assert m["GrowthTermsCartPoleVOne"].startswith("at the same budget and on the same seeds (")
    assert m["GrowthRepeatsCartPoleVOne"] == (
        r" Its settings are the main row's, so \texttt{tl\_thesis} repeats \texttt{tl}, seed by seed: "
        "the two lines are one result."
    )


def test_figures_read_the_comparison_and_growth_variants_get_their_own(results):
    root, _, _ = results
    data = FigureData.read(root / "summary.csv", root / "missing.csv", root / "curves.csv")
    assert list(data.summary["experiment"].unique()) == ["tl", "lin"]
    assert set(data.curves["experiment"]) == {"tl", "lin"} and "tl_thesis" in set(data.all_curves["experiment"])
    rows = load_experiments(
        _table(
            root,
            "tl\tCartPole-v1\ttree\tlinear\t2\t\n"
            "lin\tCartPole-v1\tlinear\t\t2\t\n"
            "tl_thesis\tCartPole-v1\ttree\tlinear\t2\tgrowth\n",
        )
    )
    envs = env_runs(rows)
    assert (envs["CartPole-v1"].sweep, envs["CartPole-v1"].growth) == (False, True)  # growth rows make no sweep
    stems = figure_stems(envs)
    assert "growthrules_CartPole-v1" in stems and "sweep_CartPole-v1" not in stems
    assert tables.growth_slugs(rows) == ["CartPole-v1"]


def _table(root: Path, rows: str) -> Path:
    path = root / "roles.tsv"
    path.write_text("experiment\tenv\tmodel\tleaf\tseeds\trole\n" + rows)
    return path


def test_numbers_count_growths_per_env_from_the_comparison(results):
    root, summary, _ = results
    m = numbers.compute_numbers(summary, hardware={}, software={}, reps=50)
    assert m["RunsCartPoleVOne"] == "4" and m["NumRuns"] == "4"  # the growth variant's 2 runs are not counted
    assert m["GrowthsCartPoleVOne"] == "0 of 2 runs grew" and m["GrowthsTotalCartPoleVOne"] == "0"
    assert m["GrowthVariantsCartPoleVOne"] == "1 growth variant"
    assert m["GrowthComparisonGrewCartPoleVOne"] == "2 of 4 runs grew"
    assert m["GrowthReading"] == (
        r"No tree grew on any environment (\texttt{CartPole-v1}): every final tree "
        "has its starting shape."
    )


def test_sections_leave_out_growth_figures_where_no_run_grew(results, tmp_path):
    root, _, _ = results
    figures = [tmp_path / f"{k}_CartPole-v1.pdf" for k in ("curves", "growth", "growthrules")]
    tabs = [tmp_path / "results_CartPole-v1.tex", tmp_path / "growth_CartPole-v1.tex"]
    sections.write_sections(
        root / "summary.csv",
        tmp_path / "s.tex",
        figures=figures,
        tables=tabs,
        base=tmp_path,
        missing_csv=root / "missing.csv",
    )
    text = (tmp_path / "s.tex").read_text()
    assert "{growth_CartPole-v1.pdf}" not in text  # the main tree runs never grew
    assert text.index(r"\paragraph{Growth comparison}") < text.index("{growthrules_CartPole-v1.pdf}")
    assert text.index(r"\input{results_CartPole-v1.tex}") < text.index(r"\paragraph{Growth comparison}")
    assert r"\input{growth_CartPole-v1.tex}" in text
    assert (
        r"Of the tree runs on \EnvNameCartPoleVOne, \GrowthsCartPoleVOne{} (\GrowthsTotalCartPoleVOne{} growths" in text
    )
    assert (
        r"No run of these environments is in the results yet, so they have no section: "
        r"\texttt{BipedalWalker-v3} (1 run: walk/seed100)."
    ) in text


def test_prose_names_envs_with_and_without_growth():
    counts = pd.DataFrame({"env": ["A", "A", "B"], "runs": [3, 2, 4], "grew": [1, 0, 0]})
    assert growth_reading(counts) == (
        r"Trees grew on \texttt{A} (1 of 5 tree runs). No tree grew on "
        r"\texttt{B}, so its growth figure is left out."
    )
    counts = pd.DataFrame({"env": ["A", "B", "C"], "runs": [3, 2, 4], "grew": [1, 0, 0]})
    assert growth_reading(counts).endswith(r"on \texttt{B} and \texttt{C}, so their growth figures are left out.")
