"""BLAS on one thread (tree_es.blas): a run's files do not depend on its job's threads."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from test_search import same_run

from tree_es import blas

#: 226 weights and popsize 24: pycma's covariance update is large enough for OpenBLAS to split
#: over its threads, which changed this run's tree.json before training pinned BLAS
RUN = [
    "--env", "CartPole-v1", "--model", "mlp", "--hidden", "32", "--popsize", "24",
    "--max-generations", "6", "--episodes", "1", "--val-episodes", "2", "--test-episodes", "1",
    "--seed", "0", "--quiet",
]  # fmt: skip


def test_one_thread_pins_the_loaded_openblas_and_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    for var in blas.THREAD_VARS:
        monkeypatch.setenv(var, "2")
    counts = blas.one_thread()
    assert all(os.environ[var] == "1" for var in blas.THREAD_VARS)  # what spawned workers inherit
    assert counts == [1] * len(counts)
    if sys.platform.startswith("linux"):  # numpy's wheels bundle OpenBLAS there
        assert counts, "no OpenBLAS found in /proc/self/maps"
        info = blas.info()
        assert info["threads"] == 1 and info["library"] and "openblas" in info["library"].lower()
        assert isinstance(info["core"], str) and info["core"]


def test_a_run_writes_the_same_files_whatever_blas_threads_its_job_has(tmp_path: Path) -> None:
    """Snakemake sets OPENBLAS_NUM_THREADS to a job's `threads`, which are also its workers."""
    for name, threads in (("one", "1"), ("two", "2")):
        env = {**os.environ, "OPENBLAS_NUM_THREADS": threads, "OMP_NUM_THREADS": threads}
        cmd = [sys.executable, "-m", "tree_es.cli", "train", "--out", str(tmp_path / name), "--workers", threads]
        subprocess.run([*cmd, *RUN], env=env, check=True, capture_output=True, timeout=300)
    same_run(tmp_path / "one", tmp_path / "two")
    record = json.loads((tmp_path / "two" / "run.json").read_text())
    assert record["workers"] == 2
    if sys.platform.startswith("linux"):
        assert record["blas"]["threads"] == 1


def _core_in_fresh_process(env: dict[str, str]) -> str:
    code = "import tree_es, numpy; from tree_es import blas; print(blas.info()['core'])"
    return subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    ).stdout.strip()


def test_every_avx2_machine_runs_the_same_kernels() -> None:
    from tree_es import _kernels

    if not _kernels._has_avx2():
        pytest.skip("no AVX2: OpenBLAS keeps its own choice")
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_CORETYPE"}
    assert _core_in_fresh_process(env) == _kernels.KERNELS
    assert _core_in_fresh_process({**env, "OPENBLAS_CORETYPE": "Sandybridge"}) == "Sandybridge"  # the user's wins
