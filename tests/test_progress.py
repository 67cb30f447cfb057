"""Live progress (progress.py) and `tree-es status` (status.py): log.csv grows in the final
format, a resumed log is cut back to its checkpoint, progress lines and the bar, and the
status table read from the files alone."""

from __future__ import annotations

import io
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tree_es.cli import main
from tree_es.config import TrainConfig
from tree_es.progress import PROGRESS_FILE, RunProgress, budget_fraction, format_duration, seconds_left
from tree_es.records import LOG_COLUMNS, write_csv, write_run_folder
from tree_es.search import train
from tree_es.status import collect, format_status

CONFIG = TrainConfig(env="CartPole-v1", leaf="constant", max_env_steps=4000, max_generations=0, seed=1)


def rows(n: int, steps: int = 100) -> list[dict]:
    """n log rows as search._generation writes them (floats, bools, NaN included)."""
    return [
        {
            "generation": g,
            "evaluations": 10 * g,
            "env_steps": steps * g,
            "wall_s": 0.5 * g,
            "best": 10.0 + g,
            "mean": 1.0 / 3,
            "std": 0.25,
            "best_so_far": 10.0 + g,
            "val_score": float("nan") if g % 2 else 9.5,
            "incumbent_val": 9.5,
            "sigma": 0.5,
            "n_nodes": 3,
            "depth": 1,
            "n_weights": 9,
            "grew": g == 2,
            "restarted": False,
            "nonfinite": 0,
        }
        for g in range(1, n + 1)
    ]


def final_bytes(tmp: Path, log: list[dict]) -> bytes:
    write_csv(tmp / "final.csv", LOG_COLUMNS, log)
    return (tmp / "final.csv").read_bytes()


def test_log_grows_each_generation_in_the_final_format(tmp_path: Path) -> None:
    out, log = tmp_path / "run", rows(5)
    with RunProgress(out, CONFIG, [], stream=io.StringIO()) as live:
        assert (out / "log.csv").read_bytes() == final_bytes(tmp_path, [])
        for i, row in enumerate(log, 1):
            live.update(row)
            assert (out / "log.csv").read_bytes() == final_bytes(tmp_path, log[:i])  # flushed, byte-identical
    state = json.loads((out / PROGRESS_FILE).read_text())
    assert state["status"] == "running" and state["pid"] == os.getpid() and state["config"]["max_env_steps"] == 4000
    live.done()
    assert not (out / PROGRESS_FILE).exists()


def test_resume_cuts_the_log_back_to_the_checkpoint(tmp_path: Path) -> None:
    out, log = tmp_path / "run", rows(8)
    with RunProgress(out, CONFIG, [], stream=io.StringIO()) as live:
        for row in log[:6]:  # killed after generation 6, its last checkpoint at generation 4
            live.update(row)
    with RunProgress(out, CONFIG, log[:4], stream=io.StringIO()) as live:
        assert (out / "log.csv").read_bytes() == final_bytes(tmp_path, log[:4])
        assert json.loads((out / PROGRESS_FILE).read_text())["resumed_from_generation"] == 4
        for row in log[4:]:
            live.update(row)
    assert (out / "log.csv").read_bytes() == final_bytes(tmp_path, log)


def test_lines_bar_and_exit_status(tmp_path: Path) -> None:
    lines = io.StringIO()
    with pytest.raises(RuntimeError), RunProgress(tmp_path / "a", CONFIG, [], every=1e-9, stream=lines) as live:
        for row in rows(3, steps=1000):
            live.update(row)
        raise RuntimeError("boom")
    text = lines.getvalue().splitlines()
    assert len(text) == 4  # one per generation (a tiny period), and the last again on the failure
    assert text[2].endswith(
        "gen 3  steps 3,000/4,000 (75.0%)  best 13.00  incumbent 9.50  nodes 3  2,000 steps/s  eta 0:00:00"
    )
    assert json.loads((tmp_path / "a" / PROGRESS_FILE).read_text())["status"] == "failed"

    bar = io.StringIO()
    with RunProgress(tmp_path / "b", CONFIG, [], every=10, stream=bar, tty=True) as live:
        live.update(rows(2, steps=1000)[1])
    assert bar.getvalue() == (
        "\r[############............]  50% gen 2 incumbent 9.50 nodes 3 2,000 steps/s eta 0:00:01 \n"
    )

    quiet = io.StringIO()
    with RunProgress(tmp_path / "c", CONFIG, [], every=0, stream=quiet, tty=True) as live:
        live.update(rows(1)[0])
    assert quiet.getvalue() == ""


def test_budget_and_eta() -> None:
    assert budget_fraction({"max_env_steps": 1000, "max_generations": 0}, 5, 250) == 0.25
    assert budget_fraction({"max_env_steps": 1000, "max_generations": 10}, 5, 250) == 0.5  # the nearer limit
    assert budget_fraction({"max_env_steps": 0, "max_generations": 0}, 5, 250) is None
    assert seconds_left(0.25, 100.0) == 300.0 and seconds_left(None, 100.0) is None
    assert format_duration(3725.4) == "1:02:05" and format_duration(None) == "-"


def test_train_writes_progress_lines_and_removes_progress_json(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rec = train(CONFIG, tmp_path / "cp", progress=1e-9)
    err = capsys.readouterr().err.splitlines()
    log = (tmp_path / "cp" / "log.csv").read_text().splitlines()
    assert len(err) == rec["generations"] == len(log) - 1  # a line per generation, stderr not a terminal
    assert all(f"] gen {g}  steps " in line for g, line in enumerate(err, 1))
    assert sorted(p.name for p in (tmp_path / "cp").iterdir()) == ["eval.csv", "log.csv", "run.json", "tree.json"]
    assert rec["machine"]["host"] == platform.node() and rec["machine"]["cores"] == os.cpu_count()


def write_progress(folder: Path, **fields: object) -> None:
    folder.mkdir(parents=True)
    state = {
        "status": "running",
        "config": {"max_env_steps": 1000, "max_generations": 0},
        "host": platform.node(),
        "pid": os.getpid(),
        "updated": time.time(),
        "generation": 5,
        "env_steps": 250,
        "wall_s": 100.0,
        "incumbent_val": 12.5,
        **fields,
    }
    (folder / PROGRESS_FILE).write_text(json.dumps(state))


def test_status_lists_running_finished_and_stopped_runs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    runs = tmp_path / "results" / "runs"
    write_progress(runs / "a" / "seed0")
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    write_progress(runs / "a" / "seed1", pid=int(dead.stdout))  # same host, process gone
    write_progress(runs / "a" / "seed2", host="node-7", updated=time.time() - 3600)  # silent for an hour
    write_progress(runs / "a" / "seed3", status="interrupted")
    done = runs / "b" / "seed0"
    write_run_folder(
        done,
        {"log.csv": "generation\n", "tree.json": "{}\n", "eval.csv": "episode\n"},
        {
            "config": {"max_env_steps": 1000, "max_generations": 0},
            "generations": 9,
            "env_steps": 1010,
            "wall_s": 20.2,
            "incumbent_val": 30.0,
            "test_mean": 28.25,
            "machine": {"host": "node-3"},
        },
    )
    (tmp_path / "results" / "checkpoints").mkdir()
    states = {s.run: s.state for s in collect([tmp_path / "results"])}
    assert states == {
        "runs/a/seed0": "running",
        "runs/a/seed1": "stalled",
        "runs/a/seed2": "stalled",
        "runs/a/seed3": "interrupted",
        "runs/b/seed0": "done",
    }
    assert main(["status", str(tmp_path / "results")]) == 0
    table = capsys.readouterr().out.splitlines()
    assert table[0].split() == [
        "run",
        "state",
        "steps",
        "done",
        "incumbent",
        "test",
        "steps/s",
        "elapsed",
        "left",
        "host",
    ]
    assert table[1].split() == [
        "runs/a/seed0",
        "running",
        "250/1,000",
        "25.0%",
        "12.50",
        "-",
        "2",
        "0:01:40",
        "0:05:00",
        platform.node(),
    ]
    assert table[5].split() == [
        "runs/b/seed0",
        "done",
        "1,010/1,000",
        "100.0%",
        "30.00",
        "28.25",
        "50",
        "0:00:20",
        "-",
        "node-3",
    ]
    assert table[-1] == "5 runs: 1 done, 1 interrupted, 1 running, 2 stalled"
    assert format_status([]).endswith("no runs found")
    assert main(["status", str(tmp_path / "nowhere")]) == 2
