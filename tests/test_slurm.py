"""SLURM scale-out: the workflow gives the same files through `--executor slurm` as locally.

Both tests start a throw-away one-node SLURM cluster with tests/slurm/run_slurm_test.sh
(root only; it installs Debian's slurm-wlm and munge when missing) and are marked
`slurm`, so a plain `pytest` deselects them. Run them with

    pytest -m slurm tests/test_slurm.py

`test_dummy_workflow_on_slurm` proves the cluster and the profile on a three-job
Snakefile; `test_workflow_slurm_matches_local` runs config/test.yaml once on SLURM and
once with `--cores 2` and compares the run folders and the summary.
"""

from __future__ import annotations

import csv
import importlib.util
import os
import shutil
import signal
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

pytestmark = pytest.mark.slurm

REPO = Path(__file__).resolve().parents[1]
SCRIPT = REPO / "tests" / "slurm" / "run_slurm_test.sh"
DUMMY = REPO / "tests" / "slurm" / "dummy"
TEST_CONFIG = "config/test.yaml"
# Only the training jobs go to SLURM; aggregate is a localrule. Figures, tables and the
# paper are localrules too, run the same way in both modes, and would tie this test to
# LaTeX being installed, so the target stops at the summary.
TARGET = "results/summary.csv"
TIMEOUT_S = 20 * 60
# What a copy of the workflow needs; paper/ without what the workflow writes into it.
# src/ too: both runs, and every SLURM job, import this one snapshot of the package
# (through PYTHONPATH), not whatever the working tree holds by the time they start.
WORKFLOW_PARTS = ("Snakefile", "workflow", "config", "profiles", "paper", "src")
IGNORE_ALWAYS = ("__pycache__", ".snakemake", "*.egg-info")
IGNORE_IN_PAPER = ("figures", "tables", "generated", "build", "*.pdf")


def _snakemake() -> str:
    """The snakemake next to this interpreter (the venv's), else the one on PATH."""
    beside = Path(sys.executable).with_name("snakemake")
    return str(beside) if beside.exists() else (shutil.which("snakemake") or "snakemake")


def _environment(workdir: Path) -> dict[str, str]:
    """This interpreter's bin first on PATH, so SLURM jobs find the same Python."""
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    if (workdir / "src").is_dir():
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(workdir / "src"), env.get("PYTHONPATH")]))
    env["SNAKEMAKE"] = _snakemake()
    # the script's own snakemake timeout fires first and still stops its daemons
    env["SLURM_TEST_TIMEOUT"] = str(TIMEOUT_S - 180)
    return env


def _require_cluster_tools() -> None:
    """Skip (with the reason) where the script cannot start a cluster."""
    if not sys.platform.startswith("linux") or os.geteuid() != 0:
        pytest.skip("run_slurm_test.sh needs root on Linux (apt-get, SlurmUser=root)")
    if importlib.util.find_spec("snakemake_executor_plugin_slurm") is None:
        pytest.skip("snakemake-executor-plugin-slurm is not installed: pip install -e '.[slurm]'")
    if shutil.which("slurmctld") is None and shutil.which("apt-get") is None:
        pytest.skip("no slurmctld and no apt-get to install slurm-wlm")


def _run(cmd: list[str], cwd: Path, log: Path) -> int:
    """Run cmd in its own session with output to log; on timeout interrupt, then kill, it."""
    with open(log, "w") as out:
        proc = subprocess.Popen(
            cmd,
            cwd=cwd,
            env=_environment(cwd),
            stdout=out,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            start_new_session=True,
        )
        try:
            return proc.wait(timeout=TIMEOUT_S)
        except subprocess.TimeoutExpired:
            # SIGTERM: the script cancels its jobs and stops its daemons by PID
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(timeout=120)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
            pytest.fail(f"{cmd[0]} timed out after {TIMEOUT_S} s\n{_tail(log)}")


def _tail(log: Path, lines: int = 60) -> str:
    return "\n".join(log.read_text(errors="replace").splitlines()[-lines:])


def _run_on_slurm(workdir: Path, *args: str) -> None:
    log = workdir.parent / f"{workdir.name}.slurm.log"
    rc = _run(["bash", str(SCRIPT), str(workdir), *args], workdir, log)
    last = log.read_text(errors="replace").strip().splitlines()[-1:]
    assert rc == 0 and last and last[0].startswith("run_slurm_test: PASS"), _tail(log)


def _copy_workflow(dest: Path) -> Path:
    """A copy of the repository's workflow files, without results of earlier runs."""
    dest.mkdir()
    for part in WORKFLOW_PARTS:
        src = REPO / part
        if src.is_file():
            shutil.copy2(src, dest / part)
        elif src.is_dir():
            ignore = IGNORE_ALWAYS + (IGNORE_IN_PAPER if part == "paper" else ())
            shutil.copytree(src, dest / part, ignore=shutil.ignore_patterns(*ignore))
    return dest


def _csv_rows(path: Path, drop: Callable[[str], bool]) -> list[list[str]]:
    """The CSV's rows as text, without the columns whose header drop() accepts."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    keep = [i for i, name in enumerate(rows[0]) if not drop(name)]
    return [[row[i] for i in keep] for row in rows]


def _run_folders(results: Path) -> list[Path]:
    return sorted(p.relative_to(results) for p in results.glob("runs/*/*") if p.is_dir())


def test_dummy_workflow_on_slurm(tmp_path: Path) -> None:
    """SLURM grants each job its threads, mem_mb and runtime; the localrule stays local."""
    _require_cluster_tools()
    workdir = tmp_path / "dummy"
    shutil.copytree(DUMMY, workdir)

    _run_on_slurm(workdir)

    with open(workdir / "results" / "summary.tsv", newline="") as f:
        rows = {row["sample"]: row for row in csv.DictReader(f, delimiter="\t")}
    assert set(rows) == {"a", "b", "c", "aggregate"}
    for sample in "abc":
        row = rows[sample]
        assert row["job_id"] != "none", f"{sample} did not run as a SLURM job"
        assert row["slurm_cpus"] == row["threads"]
        assert row["slurm_mem"] == f"{row['mem_mb']}M"
        assert row["slurm_time_limit"] == f"00:{int(row['runtime']):02d}:00"
    assert len({rows[s]["job_id"] for s in "abc"}) == 3
    assert rows["aggregate"]["job_id"] == "none", "the localrule ran as a SLURM job"


def test_workflow_slurm_matches_local(tmp_path: Path) -> None:
    """config/test.yaml on SLURM writes the same run folders and summary as --cores 2."""
    if not (REPO / "Snakefile").exists() or not (REPO / TEST_CONFIG).exists():
        pytest.skip(f"the workflow's Snakefile or {TEST_CONFIG} does not exist yet")
    _require_cluster_tools()
    on_slurm = _copy_workflow(tmp_path / "slurm")
    local = _copy_workflow(tmp_path / "local")

    # the target before --configfile, which takes every file name after it
    _run_on_slurm(on_slurm, TARGET, "--configfile", TEST_CONFIG)
    log = tmp_path / "local.log"
    rc = _run([_snakemake(), TARGET, "--cores", "2", "--configfile", TEST_CONFIG], local, log)
    assert rc == 0, _tail(log)

    a, b = on_slurm / "results", local / "results"
    # run.json's digest signs a record that holds its wall times, so it differs like them
    timed = lambda c: "wall" in c or c == "digest"  # noqa: E731
    assert _csv_rows(a / "summary.csv", timed) == _csv_rows(b / "summary.csv", timed)
    folders = _run_folders(a)
    assert folders and folders == _run_folders(b)
    for folder in folders:
        for name in ("tree.json", "eval.csv"):
            assert (a / folder / name).read_bytes() == (b / folder / name).read_bytes(), (
                f"{folder}/{name} differs between SLURM and local"
            )
        assert _csv_rows(a / folder / "log.csv", lambda c: c == "wall_s") == _csv_rows(
            b / folder / "log.csv", lambda c: c == "wall_s"
        ), f"{folder}/log.csv differs between SLURM and local (wall_s aside)"
