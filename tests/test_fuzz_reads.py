"""Every reader survives garbage, and readers verify (hypothesis): model files, run.json,
progress.json, --config files and checkpoints holding garbage, huge numbers, bytes that are
not UTF-8, deep nesting or control characters, and devices, FIFOs, folders and symbolic links
in their place. Each must end in exit 2, one line on stderr, no traceback, within 10 s and a
bounded amount of memory; a run folder whose digests fail is named, never reported; names
from data files reach the terminal escaped (docs/bad_input.md)."""

from __future__ import annotations

import io
import json
import os
import resource
import time
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_aggregate import write_fake_run

from tree_es.cli import main
from tree_es.records import record_digest, write_run_folder

ROOT = Path(__file__).resolve().parents[1]
TREE = (ROOT / "tests" / "data" / "lander_tree.json").read_text()
FUZZ = settings(
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
    derandomize=True,
    max_examples=40,
)
#: peak memory a single hostile input may add (the reads are capped far below this)
MEMORY_MB = 300


def _valid(kind: str) -> str:
    """A valid file of the kind, as tree-es writes it."""
    if kind == "model":
        return TREE
    if kind == "progress":
        return json.dumps({"status": "running", "config": {"max_env_steps": 10}, "generation": 1, "updated": 0})
    if kind == "run":
        return json.dumps({"config": {"env": "CartPole-v1"}, "seed": 1, "test_mean": 1.0})
    return json.dumps({"env": "CartPole-v1", "max_env_steps": 0, "max_generations": 0})


def _hostile(valid: str, how: str, n: int) -> bytes:
    """`valid` broken in one way."""
    if how == "huge_int":
        return valid.replace("1", "9" * (4300 + n), 1).encode()
    if how == "not_utf8":
        return valid.encode()[: n % len(valid)] + b"\xff\xfe" + valid.encode()[n % len(valid) :]
    if how == "deep":
        depth = 150 + 40 * n
        return ("[" * depth + "]" * depth).encode()
    if how == "control":
        return valid.replace('"', '"\x1b[2J\u202e\n', 2).encode()
    if how == "truncated":
        return valid.encode()[: n % len(valid)]
    return bytes((n * 37 + i) % 256 for i in range(n * 13))  # garbage


HOW = st.sampled_from(["huge_int", "not_utf8", "deep", "control", "truncated", "garbage"])


def _run(args: list[str]) -> tuple[int, str, str, float, float]:
    """Exit code, stderr, stdout, seconds and MB of peak memory added of `tree-es args`."""
    err, out = io.StringIO(), io.StringIO()
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    start = time.monotonic()
    with redirect_stderr(err), redirect_stdout(out):
        try:
            code = main(args)
        except SystemExit as exit_:
            code = int(exit_.code or 0)
    grew = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - peak) / 1024
    return code, err.getvalue(), out.getvalue(), time.monotonic() - start, grew


def _assert_refused(args: list[str]) -> str:
    code, err, out, seconds, grew = _run(args)
    assert code == 2, (args, err, out)
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert "\x1b" not in err + out, err
    assert seconds < 10 and grew < MEMORY_MB, (seconds, grew)
    return err


def _command(kind: str, path: Path, folder: Path) -> list[str]:
    return {
        "model": ["show", str(path)],
        "run": ["status", str(folder)],
        "progress": ["status", str(folder)],
        "config": ["train", "--out", str(folder / "new"), "--config", str(path), "--quiet"],
    }[kind]


@pytest.fixture
def place(tmp_path: Path) -> Path:
    folder = tmp_path / "runs" / "r"
    write_run_folder(folder, {"tree.json": TREE, "log.csv": "g\n1\n", "eval.csv": "e\n"}, {"seed": 1})
    return folder


def _path_of(kind: str, folder: Path) -> Path:
    return {
        "model": folder.parent / "m.json",
        "run": folder / "run.json",
        "progress": folder / "progress.json",
        "config": folder.parent / "c.json",
    }[kind]


@FUZZ
@given(kind=st.sampled_from(["model", "run", "progress", "config"]), how=HOW, n=st.integers(1, 60))
def test_garbage_files_one_line_exit_2(place: Path, kind: str, how: str, n: int) -> None:
    path = _path_of(kind, place)
    if kind == "progress":
        os.utime(place / "run.json", (0, 0))  # older than progress.json: the run is still training
    data = _hostile(_valid(kind), how, n)
    path.write_bytes(data)
    if kind == "progress":
        os.utime(place / "run.json", (0, 0))
    code, err, out, seconds, grew = _run(_command(kind, path, place))
    if code != 0 or how != "control":  # text with control characters may still be a valid file
        _assert_refused(_command(kind, path, place))
    assert "\x1b" not in err + out and seconds < 10


SPECIALS = ["/dev/zero", "fifo", "folder", "link_to_zero", "loop", "missing"]


def _special(where: Path, which: str) -> Path:
    path = where / f"special-{which}"
    if os.path.lexists(path) or which == "missing":
        return path
    if which == "/dev/zero":
        return Path("/dev/zero")
    if which == "fifo":
        os.mkfifo(path)
    elif which == "folder":
        path.mkdir()
    elif which == "link_to_zero":
        path.symlink_to("/dev/zero")
    elif which == "loop":
        path.symlink_to(path)
    return path


@pytest.mark.parametrize("which", SPECIALS)
@pytest.mark.parametrize("kind", ["model", "run", "progress", "config", "checkpoint"])
def test_devices_fifos_folders_and_links_one_line_exit_2(place: Path, kind: str, which: str) -> None:
    if kind in ("run", "progress"):
        target = _path_of(kind, place)
        target.unlink(missing_ok=True)
        if which == "missing":
            pytest.skip("a folder without the file is simply not a run folder")
        if which == "/dev/zero":
            target.symlink_to("/dev/zero")
        elif which == "fifo":
            os.mkfifo(target)
        elif which == "folder":
            target.mkdir()
        elif which == "link_to_zero":
            target.symlink_to(_special(place.parent, "fifo"))
        else:
            target.symlink_to(target)
        if kind == "progress":  # the run is still training: no run.json
            (place / "run.json").unlink()
        _assert_refused(["status", str(place.parent)])
        return
    path = _special(place.parent, which)
    if kind == "checkpoint":
        args = ["train", "--out", str(place.parent / "new"), "--checkpoint", str(path), "--quiet"]
        args += ["--max-generations", "1", "--popsize", "4", "--test-episodes", "1", "--val-episodes", "1"]
        if which in ("missing", "folder", "loop"):
            pytest.skip("no checkpoint to read (missing or a dangling link: the run starts; a folder: path checks)")
    else:
        args = _command(kind, path, place)
    _assert_refused(args)


# ---- readers that verify ---------------------------------------------------------------------
@pytest.fixture
def run(tmp_path: Path) -> Path:
    folder = tmp_path / "runs" / "a" / "seed0"
    write_fake_run(folder)
    return folder


def _edit(path: Path, change, sign: bool = False) -> None:  # type: ignore[no-untyped-def]
    """Change run.json's record; `sign`: with a digest that matches the change."""
    data = json.loads(path.read_text())
    change(data)
    path.write_text(json.dumps({**data, "digest": record_digest(data)} if sign else data))


@pytest.mark.parametrize(
    "tamper, message",
    [
        (lambda f: (f / "eval.csv").write_text("episode,seed,return,length\n0,1,9999,1\n"), "eval.csv: does not match"),
        (lambda f: _edit(f / "run.json", lambda d: d.update(test_mean=9999)), "do not match its digest"),
        (lambda f: _edit(f / "run.json", lambda d: d.pop("digest")), "has no digest"),
        (
            lambda f: _edit(f / "run.json", lambda d: d["files"].update({"../x": "0" * 64}), True),
            "'../x', which is not",
        ),
        (lambda f: _edit(f / "run.json", lambda d: d["files"].update({"/etc/passwd": "0"}), True), "'/etc/passwd'"),
        (lambda f: ((f / "log.csv").unlink(), (f / "log.csv").symlink_to("/etc/hostname")), "a symbolic link"),
    ],
)
def test_compare_status_and_evaluate_refuse_a_folder_whose_digests_fail(run: Path, tamper, message: str) -> None:  # type: ignore[no-untyped-def]
    tamper(run)
    for args in (
        ["compare", str(run), "--out", str(run.parent / "cmp")],
        ["status", str(run.parent)],
        ["evaluate", str(run / "tree.json"), "--episodes", "1"],
    ):
        err = _assert_refused(args)
        assert message in err and "9999" not in err, err
    assert not (run.parent / "cmp").exists()


def test_compare_refuses_the_same_folder_given_twice(run: Path) -> None:
    err = _assert_refused(["compare", str(run), str(run.parent / ".." / "a" / "seed0"), "--out", str(run.parent / "c")])
    assert "the same run folder as" in err and "given twice" in err


def test_names_from_data_files_are_printed_escaped(tmp_path: Path) -> None:
    data = json.loads(TREE)
    data["feature_names"] = ["\x1b[2Jx", *data["feature_names"][1:]]
    data["env"] = "LunarLander-v3"
    (tmp_path / "m.json").write_text(json.dumps(data))
    code, err, out, _, _ = _run(["show", str(tmp_path / "m.json"), "--no-prune"])
    assert code == 0 and "\x1b" not in out and "\\x1b[2Jx" in out
    folder = tmp_path / "runs" / "x\x1b[31m"
    write_fake_run(folder)
    code, err, out, _, _ = _run(["status", str(tmp_path / "runs")])
    assert code == 0 and "\x1b" not in out and "x\\x1b[31m" in out
