"""Shipped studies (issue 11.5): tables of config `shipped` are reported, never trained here.

In a copy of the workflow with config/test.yaml's runs faked (nothing to train) and a tiny
shipped table on Acrobot-v1 with one real run (a two-second train) of three expected:
Snakemake schedules no train job for the shipped rows, the summary holds the shipped run,
missing.csv and the env's results table name the two missing ones, the env gets figures,
tables and a section; a name in both tables stops Snakemake naming both files.
"""

from __future__ import annotations

import time
from pathlib import Path

import pandas as pd
import pytest
from test_aggregate import write_fake_run
from test_workflow import TEST_TABLE, copy_workflow, job_counts, snakemake, table_runs, train_jobs

SHIPPED_TSV = (
    "experiment\tenv\tmodel\tleaf\tseeds\tpopsize\tepisodes\tmax_env_steps\tvalidate_every\tval_episodes\t"
    "test_episodes\n"
    "shipped_tree\tAcrobot-v1\ttree\tlinear\t2\t6\t1\t1500\t1\t1\t2\n"
    "shipped_linear\tAcrobot-v1\tlinear\t\t1\t6\t1\t1500\t1\t1\t2\n"
)
CONFIG = ["--configfile", "config/test.yaml", "config/shipped.yaml"]
pytestmark = pytest.mark.slow  # Snakemake in a workflow copy: about 80 s in all (tests/test_growth.py: the units)


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    """The workflow copy: faked main runs, the shipped table, one real shipped run (seed 100)."""
    from tree_es.experiments import load_experiments
    from tree_es.search import train

    work = copy_workflow(tmp_path_factory.mktemp("shipped") / "wf")
    time.sleep(0.05)  # run folders strictly newer than the copied train script
    for e in load_experiments(work / TEST_TABLE):
        for _, seed in e.runs():
            write_fake_run(
                work / f"results/runs/{e.name}/seed{seed}",
                env=e.config.env,
                model=e.config.model,
                leaf=e.config.leaf,
                seed=seed,
            )
    (work / "config/shipped.tsv").write_text(SHIPPED_TSV)
    (work / "config/shipped.yaml").write_text("shipped:\n  - config/shipped.tsv\n")
    row = load_experiments(work / "config/shipped.tsv")[0]
    train(
        row.run_config(100),
        work / "results/runs/shipped_tree/seed100",
        checkpoint_path=work / "results/checkpoints/shipped_tree/seed100.ckpt",
    )
    return work


def test_shipped_runs_are_never_trained_and_their_env_gets_targets(work):
    dry = snakemake(work, "-n", *CONFIG)
    out = dry.stdout + dry.stderr
    assert dry.returncode == 0, out[-3000:]
    assert train_jobs(out) == set()  # the shipped seed101 and shipped_linear are missing, not scheduled
    assert "train" not in job_counts(out)
    for target in (
        "paper/figures/curves_Acrobot-v1.pdf",
        "paper/tables/results_Acrobot-v1.tex",
        "paper/figures/rollout_Acrobot-v1.gif",
        "paper/tables/rules_Acrobot-v1.tex",
    ):
        assert target in out, target


def test_shipped_runs_enter_the_summary_and_missing_ones_are_named(work):
    result = snakemake(
        work,
        *CONFIG,
        "--",
        "results/summary.csv",
        "paper/tables/results_Acrobot-v1.tex",
        "paper/tables/growth_counts.tex",
    )
    assert result.returncode == 0, (result.stdout + result.stderr)[-3000:]
    summary = pd.read_csv(work / "results/summary.csv")
    shipped = summary[summary["slug"] == "Acrobot-v1"]
    assert shipped[["experiment", "seed", "role", "label"]].values.tolist() == [
        ["shipped_tree", 100, "model", "tree/linear"]
    ]
    assert len(summary) == len(table_runs(work / TEST_TABLE)) + 1
    missing = pd.read_csv(work / "results/missing.csv")
    assert missing[["experiment", "seed", "reason"]].values.tolist() == [
        ["shipped_tree", 101, "no run folder"],
        ["shipped_linear", 100, "no run folder"],
    ]
    table = (work / "paper/tables/results_Acrobot-v1.tex").read_text()
    assert r"Missing runs (not counted): shipped\_tree/seed101, shipped\_linear/seed100." in table
    assert "Acrobot-v1 & tree/linear & " in (work / "paper/tables/growth_counts.tex").read_text()

    from tree_es.study.paper.sections import write_sections

    figures = [work / f"paper/figures/{kind}_Acrobot-v1.pdf" for kind in ("curves", "tree")]
    envs = write_sections(
        work / "results/summary.csv",
        work / "sections.tex",
        figures=figures,
        tables=[work / "paper/tables/results_Acrobot-v1.tex"],
        base=work / "paper",
        missing_csv=work / "results/missing.csv",
    )
    assert envs == ["CartPole-v1", "Pendulum-v1", "Acrobot-v1"]
    text = (work / "sections.tex").read_text()
    assert r"\subsection{\texttt{Acrobot-v1}}\label{sec:results-AcrobotVOne}" in text
    assert r"\input{tables/results_Acrobot-v1.tex}" in text
    assert "Runs not yet available" not in text  # Acrobot has a run, so its missing ones are in its table


def test_a_name_in_the_main_and_a_shipped_table_stops_snakemake(work):
    (work / "config/clash.tsv").write_text("experiment\tenv\tmodel\tseeds\ncartpole_mlp\tCartPole-v1\tlinear\t1\n")
    (work / "config/clash.yaml").write_text("shipped:\n  - config/clash.tsv\n")
    result = snakemake(work, "-n", "--configfile", "config/test.yaml", "config/clash.yaml")
    out = result.stdout + result.stderr
    assert result.returncode != 0 and "Job stats" not in out
    assert "experiment 'cartpole_mlp' is in both config/experiments_test.tsv and config/clash.tsv (shipped)" in out


def test_a_shipped_run_whose_row_changed_stops_snakemake_before_any_job(work):
    table = work / "config/shipped.tsv"
    table.write_text(
        SHIPPED_TSV.replace(
            "shipped_tree\tAcrobot-v1\ttree\tlinear\t2\t6", "shipped_tree\tAcrobot-v1\ttree\tlinear\t2\t7"
        )
    )
    try:
        result = snakemake(work, "-n", *CONFIG)
    finally:
        table.write_text(SHIPPED_TSV)
    out = result.stdout + result.stderr
    assert result.returncode != 0 and "Job stats" not in out
    assert (
        "results/runs/shipped_tree/seed100/run.json: trained with popsize 6 (row: 7); config/shipped.tsv, line 2 "
        "(experiment 'shipped_tree')" in out
    )


def test_the_main_table_listed_as_shipped_is_trained(work):
    (work / "config/self.yaml").write_text(f"shipped:\n  - {TEST_TABLE}\n")
    result = snakemake(work, "-n", "--configfile", "config/test.yaml", "config/self.yaml", "--forcerun", "aggregate")
    assert result.returncode == 0, result.stderr[-3000:]
    run = work / "results/runs/cartpole_mlp/seed100/run.json"
    run.unlink()
    again = snakemake(work, "-n", "--configfile", "config/test.yaml", "config/self.yaml")
    assert train_jobs(again.stdout + again.stderr) == {("cartpole_mlp", 100)}
    write_fake_run(run.parent, model="mlp", seed=100)
