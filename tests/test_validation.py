"""Bad input at every entry point: one line naming what and where, exit 2, before any compute
(docs/bad_input.md lists the classes; each has a test here or in the file it names)."""

from __future__ import annotations

import errno
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tree_es import records
from tree_es.cli import main
from tree_es.config import ConfigError
from tree_es.experiments import env_slug, load_experiments
from tree_es.records import read_run_record, remove_stale_parts, write_run_folder
from tree_es.validate import RunLock, check_run_paths, check_under

ROOT = Path(__file__).resolve().parents[1]
TREE = ROOT / "tests" / "data" / "lander_tree.json"
EXAMPLES = str(ROOT / "docs" / "examples")
QUICK = [
    "--env",
    "CartPole-v1",
    "--popsize",
    "4",
    "--episodes",
    "1",
    "--max-generations",
    "2",
    "--max-env-steps",
    "0",
    "--validate-every",
    "1",
    "--val-episodes",
    "2",
    "--test-episodes",
    "2",
    "--quiet",
]


def one_line_exit_2(args: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    try:
        code = main(args)
    except SystemExit as exit_:
        code = exit_.code
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    return err


# ---- 1, 2: names from table values; kwarg types -------------------------------------------------
def test_slugs_are_safe_and_never_collide() -> None:
    assert env_slug("BipedalWalker-v3", {"hardcore": True}) == "BipedalWalker-v3_hardcore-true"
    a, b = env_slug("BipedalWalker-v3", {"hardcore": False}), env_slug("BipedalWalker-v3", {"hardcore": "false"})
    assert a == "BipedalWalker-v3_hardcore-false" and b != a and b.startswith(a + "_h")
    evil = env_slug("corridor:Corridor-v0", {"label": "/../../../../x%#&"})
    assert set(evil) <= set("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789._-") and "/" not in evil
    assert env_slug("ALE/Pong-v5") == env_slug("ALE-Pong-v5") == "ALE-Pong-v5"  # readable; a table refuses both:


def _table(tmp_path: Path, *rows: str, header: str = "experiment\tenv\tenv_kwargs\tmodel\tseeds") -> Path:
    path = tmp_path / "t.tsv"
    path.write_text("\n".join([header, *rows]) + "\n")
    return path


def test_kwarg_types_env_errors_and_every_problem_at_once(tmp_path: Path) -> None:
    path = _table(
        tmp_path,
        'a\tBipedalWalker-v3\t{"hardcore": "false"}\ttree\t1',
        'b\tLunarLander-v3\t{"gravity": 5}\ttree\t1',
        "c\tCartPole-v1\t\ttree\t1",
        'd\tCartPole-v1\t{"render_mode": "human"}\ttree\t1',
    )
    with pytest.raises(ConfigError) as err:
        load_experiments(path)
    lines = str(err.value).splitlines()
    assert lines == [
        f"{path}, line 2 (experiment 'a'), column env_kwargs: hardcore=\"false\" for BipedalWalker-v3 must be true "
        "or false like its default false",
        f"{path}, line 3 (experiment 'b'), column env_kwargs: making LunarLander-v3 with env_kwargs "
        '{"gravity": 5} failed (AssertionError: gravity (current value: 5) must be between -12 and 0)',
        f"{path}, line 5 (experiment 'd'), column env_kwargs: render_mode is set by tree-es, not by env_kwargs",
    ]


def test_rows_naming_the_same_files_are_refused(tmp_path: Path) -> None:
    path = _table(tmp_path, "a\tALE/Pong-v5\t\ttree\t1", "b\tALE-Pong-v5\t\ttree\t1")
    with pytest.raises(
        ConfigError,
        match=r"line 3 \(experiment 'b'\), column env_kwargs: names the same files "
        r"\(ALE-Pong-v5\) as the different environment on line 2",
    ):
        load_experiments(path, check_envs=False)


# ---- 9: encodings ----------------------------------------------------------------------------------
def test_a_byte_order_mark_is_accepted_and_other_encodings_refused(tmp_path: Path) -> None:
    path = tmp_path / "t.tsv"
    path.write_bytes("\ufeffexperiment\tenv\tmodel\tseeds\na\tCartPole-v1\ttree\t1\n".encode())
    assert [e.name for e in load_experiments(path)] == ["a"]
    path.write_bytes("experiment\tenv\tmodel\tseeds\n# caf\xe9\na\tCartPole-v1\ttree\t1\n".encode("latin-1"))
    with pytest.raises(
        ConfigError, match=r"t.tsv, line 2: not UTF-8 text \(byte 0xe9\); save the experiments table as UTF-8"
    ):
        load_experiments(path)


# ---- 3: output and checkpoint paths, before training -------------------------------------------------
def test_unusable_paths_are_refused_before_training(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "file").write_text("x")
    err = one_line_exit_2(["train", "--out", str(tmp_path / "file"), *QUICK], capsys)
    assert "is a file, not a run folder; choose another --out" in err
    err = one_line_exit_2(["train", "--out", str(tmp_path / "file" / "run"), *QUICK], capsys)
    assert "is a file, not a folder" in err
    (tmp_path / "dir").mkdir()
    err = one_line_exit_2(
        ["train", "--out", str(tmp_path / "r"), "--checkpoint", str(tmp_path / "dir"), *QUICK], capsys
    )
    assert "is a folder, not a file; choose another --checkpoint" in err
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "thesis.tex").write_text("precious")
    err = one_line_exit_2(["train", "--out", str(tmp_path / "mine"), *QUICK], capsys)
    assert "holds other files than a run's (thesis.tex)" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dir", "file", "mine"]  # nothing written
    with pytest.raises(ConfigError, match="MB free, a run needs"):
        check_run_paths(tmp_path / "r", tmp_path / "r.ckpt", min_free=2**62)


def test_a_second_writer_is_refused_with_the_first_ones_pid(tmp_path: Path) -> None:
    code = (
        "import sys, time; from tree_es.validate import RunLock\n"
        f"with RunLock({str(tmp_path / 'run')!r}):\n    print('locked', flush=True); time.sleep(30)\n"
    )
    holder = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"  # type: ignore[union-attr]
        with pytest.raises(ConfigError, match=rf"another training run writes this folder \(pid {holder.pid} on "):
            RunLock(tmp_path / "run").acquire()
    finally:
        holder.kill()
        holder.wait()
    with RunLock(tmp_path / "run"):  # released when its holder died (here: SIGKILL)
        pass


# ---- 8: final files together, with digests -------------------------------------------------------
def test_the_run_folder_is_replaced_whole_and_checked_on_load(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    run = tmp_path / "run"
    tree = TREE.read_text()
    write_run_folder(run, {"tree.json": tree, "log.csv": "a\n1\n", "eval.csv": "b\n"}, {"seed": 3})
    record = read_run_record(run)
    assert record["seed"] == 3 and record["files"]["tree.json"] == records.digest(tree)
    real = os.replace
    calls = []

    def kill_at_second_rename(src: object, dst: object) -> None:
        calls.append(src)
        if len(calls) == 2:
            raise KeyboardInterrupt  # a kill between "old folder away" and "new folder in"
        real(src, dst)

    monkeypatch.setattr(records.safeio, "exchange", lambda a, b: False)  # where no atomic swap exists
    monkeypatch.setattr(records.os, "replace", kill_at_second_rename)
    with pytest.raises(KeyboardInterrupt):
        write_run_folder(run, {"tree.json": tree.replace("1", "2"), "log.csv": "x\n", "eval.csv": "y\n"}, {"seed": 4})
    monkeypatch.undo()
    assert read_run_record(run)["seed"] == 3 and (run / "log.csv").read_text() == "a\n1\n"  # the old run, whole
    assert not list(tmp_path.glob(".run.*"))
    (run / "tree.json").write_text(tree.replace('"env"', '"env" ', 1))  # a tree.json of another run
    with pytest.raises(Exception, match="does not match .*run.json"):
        read_run_record(run)


def test_killed_between_renames_the_old_folder_comes_back(tmp_path: Path) -> None:
    run = tmp_path / "run"
    write_run_folder(run, {"tree.json": "{}"}, {"seed": 1})
    os.replace(run, tmp_path / ".run.old-123")
    remove_stale_parts(run)
    assert read_run_record(run)["seed"] == 1


def test_evaluate_and_show_refuse_a_tree_json_of_another_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = tmp_path / "run"
    write_run_folder(run, {"tree.json": TREE.read_text()}, {"seed": 2})
    shutil.copy(TREE, run / "tree.json")
    (run / "tree.json").write_text(TREE.read_text() + "\n")
    for command in ("evaluate", "show"):
        err = one_line_exit_2([command, str(run / "tree.json")], capsys)
        assert "does not match" in err and "files of two runs" in err


# ---- 6: model files -------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda d: d.update(env=["LunarLander-v3"]), "'env' must be an id and 'env_kwargs' an object"),
        (
            lambda d: d.update(env="CartPole-v1"),
            "inputs to .* outputs, but CartPole-v1 has 4 observations and 2 actions",
        ),
        (lambda d: d.update(visits="many"), "'visits' must be one count"),
        (lambda d: d.update(model=[1, 2]), "unknown model kind None; known: tree, linear, mlp"),
    ],
)
def test_bad_model_files_one_line(tmp_path: Path, edit, message: str, capsys: pytest.CaptureFixture[str]) -> None:  # type: ignore[no-untyped-def]
    data = json.loads(TREE.read_text())
    edit(data)
    path = tmp_path / "model.json"
    path.write_text(json.dumps(data))
    err = one_line_exit_2(["evaluate", str(path), "--episodes", "1"], capsys)
    assert re.search(message, err), err


def test_non_finite_weights_are_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    text = TREE.read_text()
    start = text.index('"weights": [') + len('"weights": [')
    path = tmp_path / "m.json"
    path.write_text(text[:start] + "NaN, " + text[start:].split(",", 1)[1])
    err = one_line_exit_2(["show", str(path)], capsys)
    assert "non-finite weights" in err


# ---- 10: disk full ---------------------------------------------------------------------------------
def test_a_full_disk_leaves_no_tmp_and_one_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from tree_es import checkpoint

    def full(fd: int) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(checkpoint.os, "fsync", full)
    code = main(["train", "--out", str(tmp_path / "run"), *QUICK, "--checkpoint-every", "1"])
    err = capsys.readouterr().err
    assert code == 1 and err.strip() == "tree-es train: cannot write or read: No space left on device", err
    assert not [p for p in tmp_path.rglob("*") if p.name.endswith(".tmp")]


# ---- 1: pipeline paths stay under the output folders ------------------------------------------------
def test_paths_outside_the_output_folders_are_refused(tmp_path: Path) -> None:
    check_under(["results/runs/a/seed0/run.json", "paper/figures/x.pdf"], ("results", "paper"), tmp_path)
    with pytest.raises(ConfigError, match=r"1 output path\(s\) outside results, paper: paper/figures/../../../x.pdf"):
        check_under(["paper/figures/../../../x.pdf"], ("results", "paper"), tmp_path)


@pytest.mark.slow
def test_a_path_like_kwarg_writes_nothing_outside_results_and_paper(tmp_path: Path) -> None:
    from test_workflow import copy_workflow, snakemake

    work = copy_workflow(tmp_path / "deep" / "wf")
    (work / "config" / "evil.tsv").write_text(
        "experiment\tenv\tenv_kwargs\tmodel\tseeds\tpopsize\tepisodes\tmax_generations\tmax_env_steps\t"
        "validate_every\tval_episodes\ttest_episodes\n"
        'evil\tcorridor:Corridor-v0\t{"label": "/../../../../x%#&"}\ttree\t1\t4\t1\t2\t0\t1\t2\t2\n'
    )
    # the example module is data's to name only once the config allows it (docs/bad_input.md)
    (work / "config" / "evil.yaml").write_text("experiments: config/evil.tsv\nallow_import: [corridor]\n")
    before = {p for p in tmp_path.rglob("*")}
    env = {**os.environ, "PYTHONPATH": EXAMPLES + os.pathsep + os.environ.get("PYTHONPATH", "")}
    os.environ["PYTHONPATH"] = env["PYTHONPATH"]
    try:
        p = snakemake(work, "--cores", "1", "--configfile", "config/evil.yaml", "--", "results/summary.csv", "tables")
    finally:
        os.environ["PYTHONPATH"] = env["PYTHONPATH"].split(os.pathsep, 1)[1]
    assert p.returncode == 0, p.stderr[-3000:]
    new = {q for q in tmp_path.rglob("*")} - before
    allowed = [work / d for d in ("results", "paper", "logs", ".snakemake")]
    outside = [q for q in new if not any(a == q or a in q.parents for a in allowed)]
    assert not outside, outside
    assert list((work / "paper" / "tables").glob("results_corridor-Corridor-v0_label-*_h*.tex"))
