"""The benchmarks run end to end in their quick modes (this checks that they work, not timings)."""

from __future__ import annotations

import importlib.util
import re
import subprocess
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_fitness.py"


def test_quick_benchmark_runs_and_prints_a_summary() -> None:
    done = subprocess.run([sys.executable, str(BENCH), "--quick"], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    out = done.stdout
    for heading in ("## 1.", "## 2.", "## 3.", "## 4.", "## summary"):
        assert heading in out
    summary = out.split("## summary")[1]
    measured = r"\s+\d+\.\d{3}\s+target >= "  # a value and its target (no verdict in quick mode)
    assert re.search(r"policy: full / raw steps/s, LunarLander-v3" + measured, summary), summary
    assert re.search(r"workers: 2 vs 1 speedup, LunarLander-v3" + measured, summary), summary
    envpool = r"envpool: generation speedup, LunarLander-v3"
    if importlib.util.find_spec("envpool") is None:
        assert re.search(envpool + r"\s+skipped\s+\(envpool not installed\)", summary), summary
    else:
        assert re.search(envpool + measured, summary), summary
    assert re.search(r"CMA-ES share, \d+ nodes, default BLAS threads\s+\d+\.\d%\s+target < ", summary), summary
    assert "same episodes: yes" in out and "identical: yes" in out
    assert "FAIL" not in out  # quick mode gives no verdicts


def _bench_module():
    spec = importlib.util.spec_from_file_location("bench_fitness", BENCH)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def test_the_schedule_bound_follows_the_row_sharing() -> None:
    bound = _bench_module().schedule_bound
    assert bound([5, 5, 5, 5]) == 2.0  # even rows split evenly
    # 2 rows live per process: one takes the 10-step row and a 1-step row, the other the two
    # 1-step rows; the first then steps its long row alone: 13 row-steps over 2 + 9
    assert bound([10, 1, 1, 1]) == 13 / 11
    assert bound([4] * 8, workers=1) == 1.0
    # one process at a time per row: a single 7-step row cannot be shared
    assert bound([7], reserve=0.0) == 1.0
    # no reserve: one process takes both long rows (4 live each) and steps them alone, 4 + 2 x 7
    assert bound([8, 8, 1, 1, 1, 1, 1, 1], reserve=0.0) == 22 / 18
    # a larger reserve keeps fewer rows live (here 1) and hands the rest out as rows end
    assert bound([8, 8, 1, 1, 1, 1, 1, 1], reserve=0.75) == 22 / 11
    # (P, E) lengths go out episode-major: each process gets one long and one short row
    assert bound([[8, 8], [1, 1]], reserve=0.0) == 2.0
    assert bound([8, 8, 1, 1], reserve=0.0) == 18 / 16  # in row order one process takes both
    code = f"import sys; sys.path.insert(0, {str(BENCH.parent)!r}); import bench_fitness as b; print(b.machine_ceiling(1, 0.02)[1])"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and re.fullmatch(r"machine .* speedup \d+\.\d\d\n", out.stdout), out.stderr[-2000:]


JOBS = BENCH.parent / "bench_jobs.py"


@pytest.mark.slow
@pytest.mark.skipif(importlib.util.find_spec("envpool") is None, reason="the walker recipe trains on envpool")
def test_quick_job_benchmark_runs_both_ways_and_finds_them_identical() -> None:
    done = subprocess.run([sys.executable, str(JOBS), "--quick"], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    assert re.search(r"B's throughput over A's: \d+\.\d\dx; results identical: True", done.stdout), done.stdout


def test_job_benchmark_compares_run_folders_without_their_wall_clock(tmp_path: Path) -> None:
    spec = importlib.util.spec_from_file_location("bench_jobs", JOBS)
    assert spec is not None and spec.loader is not None
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    for name, wall, best in (("a", "1.5", "10"), ("b", "9.25", "10"), ("c", "1.5", "11")):
        run = tmp_path / name
        run.mkdir()
        (run / "log.csv").write_text(f"generation,wall_s,best\n1,{wall},{best}\n")
        (run / "tree.json").write_text("{}")
        (run / "eval.csv").write_text("seed,return\n")
    assert bench.same_results(tmp_path / "a", tmp_path / "b")  # only the wall clock differs
    assert not bench.same_results(tmp_path / "a", tmp_path / "c")  # a score differs
    (tmp_path / "b" / "eval.csv").write_text("seed,return\n1,2.0\n")
    assert not bench.same_results(tmp_path / "a", tmp_path / "b")  # the test episodes differ
