"""The Snakemake workflow, run in a copy of the repository's workflow in tmp_path.

(a) adding a row to the table schedules only that row's training runs (plus the aggregates,
figures and tables that read them), and on the default config nothing drawn per environment
of another environment; (b) a broken table stops Snakemake before any job with messages
naming file, line, experiment and column; (c) after a crashing run under --keep-going,
partial=true writes the summary, figures and tables from the other runs and lists the crashed
run in results/missing.csv; (d) config/test.yaml end to end, for real, producing every figure
and table.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
from test_aggregate import ROOT, write_fake_run

TEST_TABLE = "config/experiments_test.tsv"
NEW_ROW = "cartpole_new\tCartPole-v1\t\tlinear\t\t2\t8\t0.5\t2\t\t\t\t\t20000\t\t\t2\t3\t5\n"


def copy_workflow(dest: Path) -> Path:
    """The files Snakemake reads (Snakefile, workflow/, config/, profiles/, paper sources)."""
    dest.mkdir(parents=True, exist_ok=True)
    shutil.copy(ROOT / "Snakefile", dest / "Snakefile")
    for folder in ("workflow", "config", "profiles"):
        shutil.copytree(ROOT / folder, dest / folder, ignore=shutil.ignore_patterns("__pycache__"))
    if (ROOT / "paper").is_dir():
        shutil.copytree(
            ROOT / "paper",
            dest / "paper",
            ignore=shutil.ignore_patterns("generated", "figures", "tables", "*.pdf", "*.aux", "*.log"),
        )
    return dest


def snakemake(cwd: Path, *args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    """Run Snakemake in `cwd` (its workflow profile profiles/default applies: 2 cores)."""
    env = {**os.environ, "SDL_VIDEODRIVER": "dummy", "MPLBACKEND": "Agg"}
    return subprocess.run(
        [sys.executable, "-m", "snakemake", *args], cwd=cwd, capture_output=True, text=True, timeout=timeout, env=env
    )


def train_jobs(output: str) -> set[tuple[str, int]]:
    """(experiment, seed) of every train job in a dry run's output."""
    return {(e, int(s)) for e, s in re.findall(r"wildcards: experiment=([^,\s]+), seed=(\d+)", output)}


def job_counts(output: str) -> dict[str, int]:
    """Rule -> number of jobs, from a dry run's "Job stats" table."""
    table = output.split("Job stats:", 1)[1].split("total", 1)[0] if "Job stats:" in output else ""
    return {m[0]: int(m[1]) for m in re.findall(r"^(\w+)\s+(\d+)\s*$", table, re.M)}


def table_runs(path: Path) -> list[tuple[str, int]]:
    from tree_es.experiments import load_experiments, runs

    return runs(load_experiments(path, check_envs=False))


# ---- (a) adding a row -----------------------------------------------------------------------
def test_adding_a_row_schedules_only_its_runs(tmp_path):
    work = copy_workflow(tmp_path / "wf")
    time.sleep(0.05)  # run folders strictly newer than the copied train script
    for experiment, seed in table_runs(work / TEST_TABLE):
        write_fake_run(work / f"results/runs/{experiment}/seed{seed}", seed=seed)
    before = snakemake(work, "-n", "--configfile", "config/test.yaml")
    assert before.returncode == 0, before.stderr
    assert train_jobs(before.stdout + before.stderr) == set()

    with open(work / TEST_TABLE, "a") as f:
        f.write(NEW_ROW)
    after = snakemake(work, "-n", "--configfile", "config/test.yaml")
    assert after.returncode == 0, after.stderr
    out = after.stdout + after.stderr
    assert train_jobs(out) == {("cartpole_new", 100), ("cartpole_new", 101)}
    counts = job_counts(out)
    assert counts["train"] == 2 and counts["aggregate"] == 1 and counts["table_results"] == 1
    assert {r for r in counts if r.startswith("figure_")} >= {"figure_curves", "figure_scores", "figure_across"}


def _jobs(output: str) -> list[tuple[str, str]]:
    """(rule, wildcards) of every job in a dry run's output."""
    jobs = re.findall(r"^(?:local)?rule (\w+):\n((?:    .*\n)+)", output, re.M)
    return [(rule, (re.search(r"wildcards: (.*)", body) or [None, ""])[1]) for rule, body in jobs]


ACROSS_ENVS = {
    # read every run, so a new row of any env reruns them: results/summary.csv (curves, missing),
    # the figures and tables over all envs, the switch table (it replays every main run), the
    # chapter's macros and sections, the PDF and the default target
    "aggregate",
    "figure_across",
    *(f"table_{k}" for k in ("results", "stats", "poi", "primary", "aggregate", "growth_counts", "markdown")),
    "table_hyperparameters",  # lists the experiments table
    "switches",
    "numbers",
    "sections",
    "paper",
    "all",
}


@pytest.mark.slow  # about a minute (three minutes on a busy machine): four dry runs of the default config
def test_a_new_lander_row_redraws_only_lander(tmp_path):
    """Every output of the default config (shipped runs included) up to date, then a copy of a
    LunarLander row under a new name: its train jobs, LunarLander's aggregates, figures, tables,
    rollout and readouts, and what is drawn across environments; nothing of another env."""
    work = copy_workflow(tmp_path / "wf")
    shutil.copytree(ROOT / "results/runs", work / "results/runs")
    dry = snakemake(work, "-n")
    assert dry.returncode == 0, dry.stderr[-3000:]
    for line in re.findall(r"^    output: (.*)$", dry.stdout, re.M):
        for name in line.split(", "):
            (work / name).parent.mkdir(parents=True, exist_ok=True)
            (work / name).touch()
    touched = snakemake(work, "--touch", "--cores", "1")  # mtimes in the DAG's order
    assert touched.returncode == 0, touched.stderr[-3000:]
    assert "Nothing to be done" in (lambda r: r.stdout + r.stderr)(snakemake(work, "-n"))

    table = work / "config/experiments.tsv"
    row = next(line for line in table.read_text().splitlines() if line.startswith("lander_linear\t"))
    with open(table, "a") as f:
        f.write("lander_copy" + row[len("lander_linear") :] + "\n")
    after = snakemake(work, "-n")
    out = after.stdout + after.stderr
    assert after.returncode == 0, out[-3000:]
    jobs = _jobs(out)
    assert train_jobs(out) == {("lander_copy", s) for s in range(100, 103)}
    per_env = {(rule, wildcards) for rule, wildcards in jobs if wildcards.startswith("slug=")}
    assert {w for _, w in per_env} == {"slug=LunarLander-v3"}
    assert {r for r, _ in per_env} >= {"aggregate_env", "figure_curves", "rollout", "animation", "tree_rules"}
    assert {r for r, w in jobs if not w} <= ACROSS_ENVS
    assert sum(job_counts(out).values()) == len(jobs) == 33, sorted(job_counts(out).items())


def test_the_switch_table_is_one_of_the_chapters_tables(tmp_path):
    """paper/tables/switches.tex (rule switches) is an input of the sections job (chapter_tables)."""
    work = copy_workflow(tmp_path / "wf")
    time.sleep(0.05)  # run folders strictly newer than the copied train script
    for experiment, seed in table_runs(work / TEST_TABLE):
        write_fake_run(work / f"results/runs/{experiment}/seed{seed}", seed=seed)
    dry = snakemake(work, "-n", "--configfile", "config/test.yaml", "--", "paper/generated/results_sections.tex")
    out = dry.stdout + dry.stderr
    assert dry.returncode == 0, out[-3000:]
    assert job_counts(out)["switches"] == 1 and train_jobs(out) == set()
    jobs = {m[0]: m[1] for m in re.findall(r"^(?:local)?rule (\w+):\n((?:    .*\n)+)", out, re.M)}
    assert "output: paper/tables/switches.tex" in jobs["switches"]
    inputs = re.search(r"input: (.*)", jobs["sections"])
    assert inputs and "paper/tables/switches.tex" in inputs[1].split(", ")


# ---- (b) broken tables ----------------------------------------------------------------------
BROKEN_ROWS = {
    # name: (row, the column named in the message, a piece of the allowed values / the problem)
    "bad_env": ("CartPol-v1\t\ttree\tlinear\t2\t8\t", "env", "did you mean CartPole-v1"),
    "bad_leaf": ("CartPole-v1\t\ttree\tcubic\t2\t8\t", "leaf", "one of constant, linear, perceptron"),
    "bad_model": ("CartPole-v1\t\tforest\tlinear\t2\t8\t", "model", "one of tree, linear, mlp"),
    "bad_backend": ("CartPole-v1\t\ttree\tlinear\t2\t8\tjax", "backend", "one of gymnasium, envpool"),
    "bad_popsize": ("CartPole-v1\t\ttree\tlinear\t2\t-5\t", "popsize", "0 (pycma's default) or an integer >= 2"),
    "bad_json": ("CartPole-v1\t{hardcore: true}\ttree\tlinear\t2\t8\t", "env_kwargs", "not valid JSON"),
    "ok": ("CartPole-v1\t\ttree\tlinear\t1\t8\t", None, None),
    "ok2": ("CartPole-v1\t\ttree\tlinear\t1\t8\t", None, None),
}
BROKEN_HEADER = "experiment\tenv\tenv_kwargs\tmodel\tleaf\tseeds\tpopsize\tbackend\n"


def _assert_stopped_before_any_job(result: subprocess.CompletedProcess) -> str:
    out = result.stdout + result.stderr
    assert result.returncode != 0
    assert "Job stats" not in out and "rule train" not in out and "Building DAG" not in out
    return out


def test_broken_rows_stop_snakemake_before_any_job(tmp_path):
    work = copy_workflow(tmp_path / "wf")
    lines = [BROKEN_HEADER] + [f"{name}\t{row}\n" for name, (row, _, _) in BROKEN_ROWS.items()]
    lines.append("ok\tCartPole-v1\t\tmlp\t\t1\t8\t\n")  # a duplicate name
    (work / "config/bad.tsv").write_text("".join(lines))
    out = _assert_stopped_before_any_job(snakemake(work, "-n", "--config", "experiments=config/bad.tsv"))
    for lineno, line in enumerate(lines, 1):
        name = line.split("\t", 1)[0]
        if name in BROKEN_ROWS and BROKEN_ROWS[name][1]:
            _, column, allowed = BROKEN_ROWS[name]
            assert f"config/bad.tsv, line {lineno} (experiment '{name}'), column {column}: " in out, (name, out)
            assert allowed in out, (name, out)
    assert f"config/bad.tsv, line {len(lines)} (experiment 'ok'), column experiment: duplicate name" in out
    assert "(experiment 'ok2')" not in out

    (work / "config/growth_bad.tsv").write_text(
        "experiment\tenv\tmodel\tseeds\tgrowth\na\tCartPole-v1\ttree\t1\tsometimes\n"
    )
    out = _assert_stopped_before_any_job(snakemake(work, "-n", "--config", "experiments=config/growth_bad.tsv"))
    assert (
        "config/growth_bad.tsv, line 2 (experiment 'a'), column growth: 'sometimes' is not allowed; "
        "expected one of off, random, visits" in out
    )


def test_broken_header_and_config_stop_snakemake(tmp_path):
    work = copy_workflow(tmp_path / "wf")
    (work / "config/bad.tsv").write_text("experiment\tenv\tseeds\tcolour\na\tCartPole-v1\t1\tred\n")
    out = _assert_stopped_before_any_job(snakemake(work, "-n", "--config", "experiments=config/bad.tsv"))
    assert "config/bad.tsv, line 1 (header): unknown column(s) colour; allowed: experiment, seeds, " in out
    assert "config/bad.tsv, line 1 (header): missing required column(s) model" in out
    out = _assert_stopped_before_any_job(snakemake(work, "-n", "--config", "colour=red"))
    assert "colour" in out and "Additional properties are not allowed" in out


# ---- (c) --keep-going with a crashing run ---------------------------------------------------
FAKE_TRAIN = '''
"""Test double of workflow/scripts/train.py: writes a synthetic run folder, or crashes."""
import sys
from pathlib import Path

sys.path.insert(0, {tests!r})
from test_aggregate import write_fake_run

w = snakemake.wildcards
if (w.experiment, w.seed) == ("crash", "101") and Path("crash.flag").exists():
    raise RuntimeError("simulated crash of crash/seed101")
cfg = snakemake.params.config
write_fake_run(Path(snakemake.output.run).parent, model=cfg["model"], leaf=cfg["leaf"], seed=int(w.seed))
'''


@pytest.mark.slow  # about 40 s: real Snakemake runs with a crashing job (.ci/run runs it)
def test_after_a_crash_partial_draws_figures_and_tables_from_the_runs_that_exist(tmp_path):
    work = copy_workflow(tmp_path / "wf")
    (work / "workflow/scripts/train.py").write_text(FAKE_TRAIN.format(tests=str(ROOT / "tests")))
    (work / "crash.flag").touch()
    (work / "config/kg.tsv").write_text(
        "experiment\tenv\tmodel\tleaf\tseeds\nok\tCartPole-v1\ttree\tlinear\t2\ncrash\tCartPole-v1\tmlp\t\t2\n"
    )
    config = ("--configfile", "config/test.yaml", "--config", "experiments=config/kg.tsv")
    result = snakemake(work, "--keep-going", *config, "--", "figures", "tables")
    out = result.stdout + result.stderr
    assert result.returncode != 0  # the crash is reported
    assert "simulated crash of crash/seed101" in out
    assert len(list(work.glob("results/runs/*/seed*/run.json"))) == 3  # the other runs went on
    assert not (work / "results/summary.csv").exists()  # downstream of the crash: nothing drawn by itself

    # the user's choice: draw from the runs that exist
    partial = snakemake(work, *config, "partial=true", "--", "figures", "tables")
    out = partial.stdout + partial.stderr
    assert partial.returncode == 0, out[-3000:]
    assert "1 of 4 runs are missing (crash/seed101)" in out
    assert "rule train" not in out
    summary = pd.read_csv(work / "results/summary.csv")
    assert sorted(zip(summary["experiment"], summary["seed"])) == [("crash", 100), ("ok", 100), ("ok", 101)]
    missing = pd.read_csv(work / "results/missing.csv")
    assert missing[["experiment", "seed"]].values.tolist() == [["crash", 101]]
    for name in ("curves", "scores", "iqm", "growth", "tree", "poi"):
        for ext in ("pdf", "png"):
            assert (work / f"paper/figures/{name}_CartPole-v1.{ext}").stat().st_size > 1000
    assert "crash/seed101" in (work / "paper/tables/results_CartPole-v1.tex").read_text()
    assert "crash/seed101" in (work / "results/summary.md").read_text()

    # fixed: the next run trains only the missing run and redraws from complete results
    (work / "crash.flag").unlink()
    dry = snakemake(work, "-n", *config, "--", "figures", "tables")
    out = dry.stdout + dry.stderr
    assert train_jobs(out) == {("crash", 101)}
    assert job_counts(out)["figure_curves"] == 1


# ---- (d) end to end -------------------------------------------------------------------------
def test_test_config_end_to_end(tmp_path):
    work = copy_workflow(tmp_path / "wf")
    start = time.perf_counter()
    result = snakemake(work, "--configfile", "config/test.yaml", "--", "figures", "tables", timeout=900)
    wall = time.perf_counter() - start
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    runs = table_runs(work / TEST_TABLE)
    summary = pd.read_csv(work / "results/summary.csv")
    assert len(summary) == len(runs) and pd.read_csv(work / "results/missing.csv").empty
    assert set(summary["label"]) == {"tree/linear", "tree/constant", "mlp", "linear"}
    for slug in ("CartPole-v1", "Pendulum-v1"):
        for kind in ("curves", "scores", "iqm", "growth", "tree", "poi"):
            for ext in ("pdf", "png"):
                assert (work / f"paper/figures/{kind}_{slug}.{ext}").stat().st_size > 1000, (kind, slug)
        assert (work / f"paper/tables/results_{slug}.tex").stat().st_size > 200
    for name in ("across.pdf", "across.png"):
        assert (work / "paper/figures" / name).stat().st_size > 1000
    for name in ("results.tex", "stats.tex", "poi.tex", "hyperparameters.tex"):
        assert r"\toprule" in (work / "paper/tables" / name).read_text()
    assert "## CartPole-v1" in (work / "results/summary.md").read_text()
    for experiment, seed in runs:
        assert (work / f"logs/train/{experiment}/seed{seed}.log").read_text().startswith("train ")
        assert (work / f"results/benchmarks/train/{experiment}/seed{seed}.tsv").exists()
    print(f"end-to-end wall time {wall:.1f} s")

    # nothing left to do; a new row trains only its own runs
    again = snakemake(work, "-n", "--configfile", "config/test.yaml", "--", "figures", "tables")
    assert "Nothing to be done" in again.stdout + again.stderr
    with open(work / TEST_TABLE, "a") as f:
        f.write(NEW_ROW)
    dry = snakemake(work, "-n", "--configfile", "config/test.yaml", "--", "figures", "tables")
    assert train_jobs(dry.stdout + dry.stderr) == {("cartpole_new", 100), ("cartpole_new", 101)}


def test_a_training_job_with_two_threads_runs_its_worker_processes(tmp_path):
    """threads: 2 (as in config/walker.yaml) makes train.py spawn a worker process, which
    imports the job's script again; the script must not run its body there."""
    work = copy_workflow(tmp_path / "wf")
    text = (work / "config/test.yaml").read_text()
    assert "  threads: 1\n" in text
    (work / "config/two.yaml").write_text(text.replace("  threads: 1\n", "  threads: 2\n"))
    target = "results/runs/cartpole_tree_linear/seed100/run.json"
    result = snakemake(work, target, "--configfile", "config/two.yaml")
    log = work / "logs/train/cartpole_tree_linear/seed100.log"
    assert result.returncode == 0, (log.read_text() if log.exists() else "") + result.stderr[-3000:]
    record = json.loads((work / target).read_text())
    assert record["workers"] == 2
    assert log.read_text().splitlines()[-1].startswith("done: test_mean ")
