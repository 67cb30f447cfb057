"""tree_es.pipeline on synthetic tables and run folders (tmp_path): exact target lists.

A main table with two environments (CartPole-v1: a tree and an mlp row; Pendulum-v1: a tree
row and a growth variant) and a shipped table on Acrobot-v1 with one of its three runs
present (the shipped rows without a run are expected, not reported): which runs are trained, which files each aggregate reads and expects, every target
list per environment, and the checks that stop the workflow before any job.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from test_aggregate import write_fake_run

from tree_es import pipeline
from tree_es.config import ConfigError
from tree_es.study import codehash
from tree_es.study.figures import FIGURES
from tree_es.study.table_registry import TABLES

MAIN = (
    "experiment\tenv\tmodel\tleaf\trole\tseeds\n"
    "cp_tree\tCartPole-v1\ttree\tlinear\t\t2\n"
    "cp_mlp\tCartPole-v1\tmlp\t\t\t1\n"
    "pe_tree\tPendulum-v1\ttree\tlinear\t\t1\n"
    "pe_grow\tPendulum-v1\ttree\tlinear\tgrowth\t1\n"
)
SHIPPED = "experiment\tenv\tmodel\tleaf\tseeds\nac_tree\tAcrobot-v1\ttree\tlinear\t2\nac_lin\tAcrobot-v1\tlinear\t\t1\n"
RUN_FILES = ("log.csv", "tree.json", "eval.csv", "run.json")


def _config(**kw) -> dict:
    return {
        "experiments": "config/main.tsv",
        "shipped": ["config/shipped.tsv"],
        "partial": False,
        "train": {"threads": 1, "runtime_factor": 2.0, "steps_per_second": {"default": 10000, "CartPole-v1": 50000}},
        "figures": {"grid_points": 50, "dpi": 80},
        "stats": {"reps": 200, "alpha": 0.05, "seed": 0},
        "sanity_checks": ["Acrobot-v1"],
        **kw,
    }


@pytest.fixture
def work(tmp_path: Path, monkeypatch) -> Path:
    """The tables, one shipped run (ac_tree/seed100) and one main run (cp_tree/seed100) present."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "config").mkdir()
    (tmp_path / "config/main.tsv").write_text(MAIN)
    (tmp_path / "config/shipped.tsv").write_text(SHIPPED)
    write_fake_run(tmp_path / "results/runs/ac_tree/seed100", env="Acrobot-v1", seed=100)
    write_fake_run(tmp_path / "results/runs/cp_tree/seed100", seed=100)
    return tmp_path


def _files(*runs: tuple[str, int]) -> list[str]:
    return [f"results/runs/{e}/seed{s}/{f}" for e, s in runs for f in RUN_FILES]


def _figures(slug: str, *kinds: str) -> list[str]:
    return [f"paper/figures/{k}_{slug}.{ext}" for k in kinds for ext in ("pdf", "png")]


def test_rows_runs_and_environments(work):
    p = pipeline.plan(_config())
    assert [e.name for e in p.reported] == ["cp_tree", "cp_mlp", "pe_tree", "pe_grow", "ac_tree"]
    assert p.slugs == ["CartPole-v1", "Pendulum-v1", "Acrobot-v1"]
    assert p.growth_slugs == ["Pendulum-v1"]
    assert p.tree_slugs == ["CartPole-v1", "Pendulum-v1", "Acrobot-v1"]
    assert list(p.experiment) == ["cp_tree", "cp_mlp", "pe_tree", "pe_grow"]  # shipped rows are never trained
    assert p.run_targets() == [
        f"results/runs/{e}/seed{s}/run.json"
        for e, s in [("cp_tree", 100), ("cp_tree", 101), ("cp_mlp", 100), ("pe_tree", 100), ("pe_grow", 100)]
    ]
    assert p.env_name("Acrobot-v1") == "Acrobot-v1"
    assert pipeline.alternatives(["a.b", "c"]) == r"a\.b|c"
    assert pipeline.alternatives([]) == "(?!)"


def test_a_shipped_table_without_runs_is_not_reported(work):
    (work / "config/more.tsv").write_text("experiment\tenv\tmodel\tseeds\nmc\tMountainCar-v0\tlinear\t1\n")
    p = pipeline.plan(_config(shipped=["config/shipped.tsv", "config/more.tsv", "config/main.tsv"]))
    assert p.shipped_tables == ("config/shipped.tsv", "config/more.tsv")  # the main table is not shipped
    assert p.slugs == ["CartPole-v1", "Pendulum-v1", "Acrobot-v1"]
    assert p.expected()[-1]["experiment"] == "mc"  # expected, so missing.csv names it


def test_what_each_aggregate_reads_and_expects(work):
    p = pipeline.plan(_config())
    # the main runs' files whether they exist or not (they are trained); of the shipped ones
    # only the files that exist
    assert p.run_files("CartPole-v1") == _files(("cp_tree", 100), ("cp_tree", 101), ("cp_mlp", 100))
    assert p.run_files("Acrobot-v1") == _files(("ac_tree", 100))
    assert p.run_files() == [*p.run_files("CartPole-v1"), *p.run_files("Pendulum-v1"), *_files(("ac_tree", 100))]
    assert p.expected("Acrobot-v1") == [
        {"experiment": "ac_tree", "seed": s, "slug": "Acrobot-v1", "label": "tree/linear", "role": "model", "path": p}
        for s, p in [(100, "results/runs/ac_tree/seed100"), (101, "results/runs/ac_tree/seed101")]
    ] + [
        {
            "experiment": "ac_lin",
            "seed": 100,
            "slug": "Acrobot-v1",
            "label": "linear",
            "role": "model",
            "path": "results/runs/ac_lin/seed100",
        }
    ]
    assert [r["role"] for r in p.expected("Pendulum-v1")] == ["model", "growth"]
    assert len(p.expected()) == 8


def test_partial_reads_only_the_runs_that_exist_and_trains_nothing(work):
    assert not pipeline.plan(_config(partial="false")).partial
    assert pipeline.plan(_config(partial="true")).partial  # as --config partial=true gives it
    p = pipeline.plan(_config(partial=True))
    assert p.run_targets() == [] and p.experiment == {}  # the train rule matches no run
    assert p.run_files("CartPole-v1") == _files(("cp_tree", 100))
    assert p.run_files("Pendulum-v1") == []
    assert len(p.expected()) == 8  # the others are named in missing.csv


def test_figure_targets_per_environment(work):
    p = pipeline.plan(_config())
    assert p.figure_files("CartPole-v1") == _figures(
        "CartPole-v1", "curves", "curves_wall", "scores", "iqm", "growth", "tree", "poi"
    )
    assert p.figure_files("Pendulum-v1") == _figures(
        "Pendulum-v1", "curves", "curves_wall", "scores", "iqm", "growth", "growthrules", "tree"
    )
    # ac_lin has no run, so Acrobot-v1 has no baseline to compare the tree with (no poi)
    assert p.figure_files("Acrobot-v1") == _figures(
        "Acrobot-v1", "curves", "curves_wall", "scores", "iqm", "growth", "tree"
    )
    assert p.figure_files() == [
        *p.figure_files("CartPole-v1"),
        *p.figure_files("Pendulum-v1"),
        *p.figure_files("Acrobot-v1"),
        *(f"paper/figures/across.{ext}" for ext in ("pdf", "png")),
    ]


def test_table_rollout_readout_and_paper_targets(work):
    p = pipeline.plan(_config())
    assert p.table_files("CartPole-v1") == ["paper/tables/results_CartPole-v1.tex"]
    assert p.table_files("Pendulum-v1") == [
        "paper/tables/results_Pendulum-v1.tex",
        "paper/tables/growth_Pendulum-v1.tex",
    ]
    across = ["results", "stats", "poi", "primary", "aggregate", "growth_counts", "hyperparameters"]
    assert p.table_files() == [
        *(f"paper/tables/results_{s}.tex" for s in p.slugs),
        "paper/tables/growth_Pendulum-v1.tex",
        *(f"paper/tables/{name}.tex" for name in across),
        "results/summary.md",
    ]
    assert p.rollout_files("Acrobot-v1") == [f"paper/figures/rollout_Acrobot-v1.{e}" for e in ("pdf", "png", "gif")]
    assert p.rollout_files(ext=("pdf",)) == [f"paper/figures/rollout_{s}.pdf" for s in p.slugs]
    assert p.readout_files("Pendulum-v1") == [
        "paper/tables/rules_Pendulum-v1.tex",
        "paper/figures/animation_Pendulum-v1.gif",
    ]
    assert p.readout_files() == [
        *(f"paper/tables/rules_{s}.tex" for s in p.slugs),
        *(f"paper/figures/animation_{s}.gif" for s in p.slugs),
        "paper/tables/switches.tex",
    ]
    assert p.env_files("Pendulum-v1") == [
        *p.figure_files("Pendulum-v1"),
        *p.table_files("Pendulum-v1"),
        *p.rollout_files("Pendulum-v1"),
        *p.readout_files("Pendulum-v1"),
    ]
    chapter = [
        "paper/generated/numbers.tex",
        "paper/generated/results_sections.tex",
        "paper/generated/setup_envs.tex",
    ]
    assert p.paper_files(pdf=False) == [*chapter, *p.rollout_files(), *p.readout_files()]
    assert p.paper_files(pdf=True) == [*chapter, "paper/thesis.pdf", *p.rollout_files(), *p.readout_files()]
    assert p.chapter_figures() == [f for f in p.figure_files() if f.endswith(".pdf")] + p.rollout_files(ext=("pdf",))
    assert p.chapter_tables() == [
        *(t for t in p.table_files() if t.endswith(".tex")),
        *(f"paper/tables/rules_{s}.tex" for s in p.slugs),
        "paper/tables/switches.tex",
    ]
    assert p.default_targets(pdf=False) == [
        *p.run_targets(),
        "results/summary.csv",
        "results/curves.csv",
        "results/missing.csv",
        *p.figure_files(),
        *p.table_files(),
        *p.paper_files(pdf=False),
    ]
    p.check_paths()


def test_rule_inputs(work):
    p = pipeline.plan(_config())
    assert p.aggregate_files("{slug}") == {
        "summary": "results/envs/{slug}/summary.csv",
        "curves": "results/envs/{slug}/curves.csv",
        "missing": "results/envs/{slug}/missing.csv",
    }
    assert p.figure_inputs(FIGURES["curves"]) == p.aggregate_files("{slug}")
    assert p.figure_inputs(FIGURES["scores"]) == {
        "summary": "results/envs/{slug}/summary.csv",
        "missing": "results/envs/{slug}/missing.csv",
    }
    across = {"summary": "results/summary.csv", "missing": "results/missing.csv"}
    assert p.figure_inputs(FIGURES["across"]) == {**across, "anchors": "results/random_policy.csv"}
    assert p.table_inputs(TABLES["growth_env"], "s.yaml") == p.figure_inputs(FIGURES["scores"])
    assert p.table_inputs(TABLES["stats"], "s.yaml") == across
    assert p.table_inputs(TABLES["primary"], "s.yaml") == {**across, "primary": "config/primary.yaml"}
    assert p.table_inputs(TABLES["aggregate"], "s.yaml") == p.figure_inputs(FIGURES["across"])
    assert p.table_inputs(TABLES["hyperparameters"], "s.yaml") == {
        "experiments": ["config/main.tsv", "config/shipped.tsv"],
        "schema": "s.yaml",
    }
    assert pipeline.runs_folder(p.run_files("CartPole-v1")) == "results/runs"
    assert pipeline.runs_folder([]) == "results/runs"
    with pytest.raises(ValueError, match="several folders"):
        pipeline.runs_folder(["a/x/seed1/run.json", "b/x/seed1/run.json"])


def test_rule_settings(work):
    p = pipeline.plan(_config())
    assert p.run_config("cp_tree", 101)["seed"] == 101
    with pytest.raises(ConfigError, match="cp_tree has seeds 100..101 in config/main.tsv, not seed 7"):
        p.run_config("cp_tree", 7)
    # 3,000,000 steps (the default budget) at 50000 steps/s, x2, + 60 s: 3 minutes; Pendulum-v1 at
    # the default 10000 steps/s: 11 minutes, 6 with two workers
    assert (p.train_runtime("cp_tree", 1), p.train_runtime("pe_tree", 1), p.train_runtime("pe_tree", 2)) == (3, 11, 6)
    stats = {"reps": 200, "alpha": 0.05, "seed": 0, "sanity_checks": ["Acrobot-v1"]}
    assert p.figure_options == {"grid_points": 50, "dpi": 80, **stats} and p.table_options == stats
    assert p.figure_caption(FIGURES["across"], None) == FIGURES["across"].report.format(env="every environment")
    # one random policy per reported env (ac_lin has no run, but ac_tree shares its env)
    assert p.random_policy_envs == [(s, s, {}) for s in ("CartPole-v1", "Pendulum-v1", "Acrobot-v1")]
    assert set(pipeline.CODE) == {
        "aggregate",
        "figures",
        "tables",
        "numbers",
        "sections",
        "rollout",
        "readout",
        "switches",
    }
    assert pipeline.code("tables") == codehash.code_hash("tree_es.study.table_registry")


def test_a_name_in_two_tables_and_a_stale_shipped_run_stop_the_plan(work):
    (work / "config/main.tsv").write_text(MAIN + "ac_lin\tCartPole-v1\tlinear\t\t\t1\n")
    with pytest.raises(ConfigError, match="'ac_lin' is in both config/main.tsv and config/shipped.tsv"):
        pipeline.plan(_config())
    (work / "config/main.tsv").write_text(MAIN)
    (work / "config/shipped.tsv").write_text(
        SHIPPED.replace("ac_tree\tAcrobot-v1\ttree\tlinear", "ac_tree\tAcrobot-v1\ttree\tconstant")
    )
    with pytest.raises(ConfigError, match=r"results/runs/ac_tree/seed100/run.json: trained with leaf 'linear'"):
        pipeline.plan(_config())
    (work / "config/shipped.tsv").write_text("experiment\tenv\tmodel\tseeds\tcolour\n")
    with pytest.raises(ConfigError, match="the shipped experiments table is invalid:\nconfig/shipped.tsv, line 1"):
        pipeline.plan(_config())
    with pytest.raises(ConfigError, match="the experiments table is invalid"):
        pipeline.plan(_config(experiments="config/none.tsv"))
