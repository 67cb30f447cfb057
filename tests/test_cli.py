"""The tree-es command: help, training, show, evaluate, and one-line usage errors (exit 2)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from tree_es.cli import main


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "tree_es.cli", *args], capture_output=True, text=True, timeout=120)


def test_help_explains_every_option() -> None:
    out = run("train", "--help").stdout
    for flag in (
        "--env",
        "--env-kwargs",
        "--leaf",
        "--seed",
        "--out",
        "--patience",
        "--max-env-steps",
        "--workers",
        "--popsize",
        "--sigma0",
        "--episodes",
        "--init-depth",
        "--growth",
        "--model",
        "--backend",
    ):
        assert flag in out
    flat = " ".join(out.split())
    assert "(default: None)" not in flat
    assert "(default: 1) (default:" not in flat  # each default shown once
    assert "--init-depth INIT_DEPTH Depth of the complete tree" in flat and "(default: 1)" in flat


@pytest.mark.parametrize(
    "args, message",
    [
        (["train", "--env", "CartPole-v1", "--leaf", "relu", "--out", "x"], "invalid choice: 'relu'"),
        (
            ["train", "--env", "CartPole-v1", "--popsize", "-3", "--out", "x"],
            "popsize: expected 0 (pycma's default) or an integer >= 2 and <= 10000, got -3",
        ),
        (["train", "--env", "CartPol-v1", "--out", "x"], "'CartPol-v1' is not a registered Gymnasium id"),
        (["train", "--env", "CartPole-v1", "--env-kwargs", "{bad", "--out", "x"], "env_kwargs is not valid JSON"),
        (
            ["train", "--env", "CartPole-v1", "--sigma0", "abc", "--out", "x"],
            "argument --sigma0: 'abc' is not a number; expected a finite number >= 1e-12 and <= 10000",
        ),
        (["train", "--env", "FrozenLake-v1", "--out", "x"], "observation space Discrete(16) is not supported"),
        (
            ["train", "--env", "CartPole-v1", "--workers", "0", "--out", "x"],
            "--workers: expected an integer from 1 to ",
        ),
        (["train", "--env", "CartPole-v1", "--workers", "100000", "--out", "x"], "(the cores this process may use)"),
        (["train", "--env", "CartPole-v1", "--progress", "-1", "--out", "x"], "--progress: expected seconds >= 0"),
        (["show", "tests/data/lander_tree.json", "--digits", "0"], "--digits: expected an integer from 1 to 17"),
        (["evaluate", "tests/data/lander_tree.json", "--csv", "tests"], "--csv tests: expected a file name"),
        (["show", "does-not-exist.json"], "no such file"),
    ],
)
def test_bad_arguments_one_line_exit_2(args: list[str], message: str, capsys: pytest.CaptureFixture[str]) -> None:
    try:
        code = main(args)
    except SystemExit as exit_:  # argparse's own errors
        code = exit_.code
    err = capsys.readouterr().err
    assert code == 2, err
    assert message in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_usage_error_in_a_real_process_has_no_traceback() -> None:
    p = run("train", "--env", "CartPole-v1", "--max-nodes", "0", "--out", "x")
    assert (
        p.returncode == 2
        and p.stderr.strip() == "tree-es train: error: config: max_nodes: expected an integer >= 1 and <= 4095, got 0"
    )


def test_train_show_evaluate(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "cp"
    assert (
        main(["train", "--env", "CartPole-v1", "--leaf", "constant", "--seed", "0", "--out", str(out), "--quiet"]) == 0
    )
    line = capsys.readouterr().out
    rec = json.loads((out / "run.json").read_text())
    assert rec["solved"] is True  # a constant-leaf tree balances CartPole on the default settings
    assert "(solved, threshold 475.0)" in line and f"test {rec['test_mean']:.1f} " in line
    assert main(["show", str(out / "tree.json"), "--stats"]) == 0
    text = capsys.readouterr().out
    assert "pole_angle" in text and "action: push_" in text and "visits" in text
    assert main(["show", str(out / "tree.json"), "--dot"]) == 0
    assert capsys.readouterr().out.startswith("digraph tree {")
    assert main(["evaluate", str(out / "tree.json"), "--episodes", "100"]) == 0
    mean = float(capsys.readouterr().out.split("mean ")[1].split()[0])
    assert mean == pytest.approx(json.loads((out / "run.json").read_text())["test_mean"], abs=0.01)


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda text: text[: len(text) // 2], "not valid JSON (truncated?)"),
        (lambda text: text.replace('"version": 1', '"version": 7', 1), "version 7 is not supported"),
        (lambda text: text.replace('"weights": [', '"weights": [0.5, ', 1), "expected"),
    ],
)
def test_bad_tree_files(tmp_path: Path, mutate, message: str, capsys: pytest.CaptureFixture[str]) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "cp"
    main(["train", "--env", "CartPole-v1", "--leaf", "constant", "--out", str(out), "--quiet", "--test-episodes", "2"])
    bad = tmp_path / "bad.json"
    bad.write_text(mutate((out / "tree.json").read_text()))
    assert main(["show", str(bad)]) == 2
    assert message in capsys.readouterr().err
