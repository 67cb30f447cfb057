"""Reruns follow the code (issue 12.3): tree_es.study.codehash, and the workflow it drives.

The unit tests check which files a rule's hash covers; the slow test runs a copy of the
workflow with a copy of the package, edits a statistics function there, and checks with
`snakemake -n` that every table, figure and macro file that uses it is scheduled again,
and that an edit to a module none of them imports schedules nothing.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_aggregate import ROOT
from test_workflow import FAKE_TRAIN, copy_workflow, job_counts

from tree_es.study import codehash


def _names(paths: list[Path]) -> set[str]:
    return {p.relative_to(codehash.ROOT).as_posix() for p in paths}


def test_figure_hash_covers_what_the_figures_import():
    files = _names(codehash.closure("tree_es.study.figures"))
    # the drawing code, the statistics behind the bands and CIs, the best-run rule, and the
    # tree and records modules the tree diagram loads
    assert {
        "study/figures/registry.py",
        "study/figures/curves.py",
        "study/stats.py",
        "study/style.py",
        "study/aggregate.py",
        "tree.py",
        "records.py",
        "study/__init__.py",
        "__init__.py",
    } <= files
    assert "cli.py" not in files and "search.py" not in files


def test_table_and_macro_hashes_cover_the_statistics_and_the_latex_module():
    for entry in ("tree_es.study.tables", "tree_es.study.paper.numbers"):
        assert {"study/stats.py", "study/latex.py"} <= _names(codehash.closure(entry)), entry


def test_relative_and_absolute_imports_are_followed(tmp_path):
    pkg = tmp_path / "tree_es"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "sub" / "a.py").write_text("from . import b\nfrom ..c import f\n")
    (pkg / "sub" / "b.py").write_text("def g():\n    import tree_es.d\n")
    (pkg / "c.py").write_text("import os\n")
    (pkg / "d.py").write_text("")
    (pkg / "e.py").write_text("")
    files = {p.relative_to(pkg).as_posix() for p in codehash.closure("tree_es.sub.a", root=pkg)}
    assert files == {"__init__.py", "sub/__init__.py", "sub/a.py", "sub/b.py", "c.py", "d.py"}
    before = codehash.code_hash("tree_es.sub.a", root=pkg)
    (pkg / "e.py").write_text("x = 1\n")  # not imported: same hash
    codehash.code_hash.cache_clear()
    assert codehash.code_hash("tree_es.sub.a", root=pkg) == before
    (pkg / "d.py").write_text("x = 1\n")  # imported inside a function: a new hash
    codehash.code_hash.cache_clear()
    assert codehash.code_hash("tree_es.sub.a", root=pkg) != before


TABLE = "experiment\tenv\tmodel\tleaf\tseeds\ntl\tCartPole-v1\ttree\tlinear\t2\nmlp\tCartPole-v1\tmlp\t\t2\n"
TARGETS = ("figures", "tables", "paper/generated/numbers.tex")
STUDY_RULES = {
    "table_stats",
    "table_results_env",
    "numbers",
    "figure_curves",
    "figure_scores",
    "figure_iqm",
    "figure_poi",
}


def _snakemake(work: Path, *args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(work / "src"), "SDL_VIDEODRIVER": "dummy", "MPLBACKEND": "Agg"}
    return subprocess.run(
        [
            sys.executable,
            "-m",
            "snakemake",
            "--configfile",
            "config/test.yaml",
            "--config",
            "experiments=config/r.tsv",
            *args,
            "--",
            *TARGETS,
        ],
        cwd=work,
        capture_output=True,
        text=True,
        timeout=900,
        env=env,
    )


@pytest.mark.slow
def test_a_statistics_edit_reruns_tables_figures_and_macros(tmp_path):
    work = copy_workflow(tmp_path / "wf")
    shutil.copytree(ROOT / "src" / "tree_es", work / "src" / "tree_es", ignore=shutil.ignore_patterns("__pycache__"))
    (work / "workflow/scripts/train.py").write_text(FAKE_TRAIN.format(tests=str(ROOT / "tests")))
    (work / "config/r.tsv").write_text(TABLE)
    done = _snakemake(work, "--cores", "2")
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    again = _snakemake(work, "-n")
    assert "Nothing to be done" in again.stdout + again.stderr

    time.sleep(0.05)
    cli = work / "src/tree_es/cli.py"  # imported by no study rule
    cli.write_text(cli.read_text() + "\n# an edit\n")
    assert "Nothing to be done" in (lambda r: r.stdout + r.stderr)(_snakemake(work, "-n"))

    stats = work / "src/tree_es/study/stats.py"
    text = stats.read_text()
    assert "    x = _finite(x)\n    return float(trim_mean(x, 0.25))" in text
    stats.write_text(
        text.replace(
            "    x = _finite(x)\n    return float(trim_mean(x, 0.25))",
            "    x = _finite(np.asarray(x))\n    return float(trim_mean(x, 0.25))",
        )
    )
    dry = _snakemake(work, "-n")
    counts = job_counts(dry.stdout + dry.stderr)
    assert STUDY_RULES <= set(counts), counts
    assert counts["figure_curves"] == counts["figure_iqm"] == 1 and "train" not in counts and "aggregate" not in counts
