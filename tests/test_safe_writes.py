"""No writes outside their folder, nothing lost (docs/bad_input.md, "Writes"): the write layer
(tree_es.safeio) at every output, lock, leftover and checkpoint path; run folders never
overwritten in place; bounds on every number; signals at any moment of a run; --out paths.
Every refusal: exit 2, one line, no traceback, nothing changed outside the named output."""

from __future__ import annotations

import io
import json
import os
import random
import resource
import signal
import stat
import subprocess
import sys
import time
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_search import same_run
from test_validation import QUICK

from tree_es import safeio
from tree_es.cli import main
from tree_es.config import ConfigError, Spec, specs
from tree_es.records import WALL_COLUMNS, read_run_record

ROOT = Path(__file__).resolve().parents[1]
FAST = settings(
    deadline=None,
    max_examples=25,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
    derandomize=True,
)
GIB = 2**30


def run(args: list[str]) -> tuple[int, str]:
    """`tree-es ARGS` in this process: exit code and stderr."""
    err = io.StringIO()
    with redirect_stderr(err), redirect_stdout(io.StringIO()):
        try:
            code = main(args)
        except SystemExit as exit_:
            code = int(exit_.code or 0)
    return code, err.getvalue()


def refused(args: list[str]) -> str:
    """Run ARGS, which must be refused: exit 2, one line, no traceback, within 10 s and 1 GiB."""
    start = time.monotonic()
    code, err = run(args)
    assert code == 2, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert time.monotonic() - start < 10, args
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024 < GIB  # kilobytes on Linux
    return err


def listing(root: Path) -> dict[str, object]:
    """Every entry under `root` as it is (symlinks not followed): a file's bytes, a link's
    target, the kind of anything else."""
    out: dict[str, object] = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            p = Path(dirpath) / name
            mode = os.lstat(p).st_mode
            key = str(p.relative_to(root))
            if stat.S_ISLNK(mode):
                out[key] = ("link", os.readlink(p))
            elif stat.S_ISREG(mode):
                out[key] = p.read_bytes()
            else:
                out[key] = safeio.kind(mode)
    return out


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished run folder, trained once for the module (tests copy it)."""
    out = tmp_path_factory.mktemp("finished") / "run"
    code, err = run(["train", "--out", str(out), *QUICK])
    assert code == 0, err
    return out


@pytest.fixture
def project(tmp_path: Path, finished_run: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A working folder holding o/run (a finished run) and notes.txt (a user's file)."""
    import shutil

    monkeypatch.chdir(tmp_path)
    (tmp_path / "o").mkdir()
    shutil.copytree(finished_run, tmp_path / "o" / "run")
    (tmp_path / "notes.txt").write_text("precious\n")
    return tmp_path


def make(kind: str, path: Path, project: Path) -> None:
    """Put a `kind` at `path`: a symlink to the user's file or to a folder, a FIFO (standing
    in for a device), a folder or a regular file."""
    if kind == "link-file":
        path.symlink_to(project / "notes.txt")
    elif kind == "link-folder":
        path.symlink_to(project / "o" / "run", target_is_directory=True)
    elif kind == "dangling":
        path.symlink_to(project / "nowhere")
    elif kind == "fifo":
        os.mkfifo(path)
    elif kind == "folder":
        path.mkdir()
    else:
        path.write_text("x\n")


# ---- the write layer ---------------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["link-file", "link-folder", "dangling", "fifo", "folder"])
def test_write_atomic_writes_only_regular_files(project: Path, kind: str) -> None:
    target = project / "out.csv"
    make(kind, target, project)
    before = listing(project)
    with pytest.raises(ConfigError, match=r"out.csv: is a (symlink|FIFO|folder), not a regular file"):
        safeio.write_atomic(target, "a\n")
    assert listing(project) == before  # the link's target too, and no temporary file left
    target2 = project / "plain.csv"
    safeio.write_atomic(target2, "1\n")
    safeio.write_atomic(target2, "2\n")
    assert target2.read_text() == "2\n" and not [p for p in project.iterdir() if safeio.is_temp_name(p.name)]


def test_a_file_tree_es_creates_is_created_anew(project: Path) -> None:
    (project / "link").symlink_to(project / "notes.txt")
    with pytest.raises(FileExistsError):
        safeio.write_new(project / "link", "x")
    with pytest.raises(ConfigError, match="is a symlink where tree-es keeps a folder of its own"):
        safeio.remove_folder(project / "link")
    assert (project / "notes.txt").read_text() == "precious\n"


# ---- evaluate --csv -----------------------------------------------------------------------------
CSV_TARGETS = ["fifo", "link-file", "model", "run-file", "run-new", "folder"]


@pytest.mark.parametrize("where", CSV_TARGETS)
def test_evaluate_csv_refuses_and_changes_nothing(project: Path, where: str) -> None:
    model = project / "o" / "run" / "tree.json"
    csv = {
        "model": model,
        "run-file": project / "o" / "run" / "eval.csv",
        "run-new": project / "o" / "run" / "more.csv",
    }.get(where, project / "out.csv")
    if where in ("fifo", "link-file", "folder"):
        make(where, csv, project)
    before = listing(project)
    err = refused(["evaluate", str(model), "--episodes", "1", "--csv", str(csv)])
    assert str(csv) in err
    assert listing(project) == before
    assert read_run_record(project / "o" / "run") is not None  # still verifies


@pytest.mark.skipif(os.geteuid() != 0 or not os.path.exists("/dev/full"), reason="replacing /dev/full needs root")
def test_evaluate_csv_never_replaces_a_device_even_as_root(project: Path) -> None:
    before = os.lstat("/dev/full")
    refused(["evaluate", "o/run/tree.json", "--episodes", "1", "--csv", "/dev/full"])
    after = os.lstat("/dev/full")
    assert stat.S_ISCHR(after.st_mode) and (after.st_ino, after.st_rdev) == (before.st_ino, before.st_rdev)


# ---- locks, leftovers, checkpoints, --out --------------------------------------------------------
OWN_NAMES = {
    "lock": ".r.lock",
    "checkpoint lock": ".r.checkpoint.pkl.lock",
    "previous folder": ".r.old-123",
    "next folder": ".r.new-123",
    "live folder": ".r.live-123",
    "checkpoint": "r.checkpoint.pkl",
}
KINDS = ["link-file", "link-folder", "dangling", "fifo", "file", "folder"]


def _hostile(name: str, kind: str) -> bool:
    """Whether `kind` at tree-es's own name `name` is not what tree-es would make there."""
    if name in ("lock", "checkpoint lock"):
        return kind != "file"
    if name.endswith("folder"):
        return kind != "folder"
    return kind not in ("file",)  # a checkpoint: a planted regular file is refused by its header


@FAST
@given(name=st.sampled_from(sorted(OWN_NAMES)), kind=st.sampled_from(KINDS))
def test_hostile_files_at_tree_es_names_change_nothing(project: Path, name: str, kind: str) -> None:
    if not _hostile(name, kind):
        return
    path = project / "o" / OWN_NAMES[name]
    make(kind, path, project)
    try:
        before = listing(project)
        refused(["train", "--out", "o/r", *QUICK])
        assert listing(project) == before
    finally:
        if path.is_dir() and not path.is_symlink():
            path.rmdir()
        else:
            path.unlink()


@pytest.mark.parametrize(
    "args",
    [
        ["--checkpoint", "o/run/log.csv"],  # inside a finished run: it would be deleted at the end
        ["--fresh", "--checkpoint", "o/run/tree.json"],  # another run's model
        ["--checkpoint", "o/r/ckpt"],  # inside --out, which is replaced whole
        ["--checkpoint", "o/.r.lock"],  # the run folder's own lock
        ["--fresh", "--checkpoint", "notes.txt"],  # not a checkpoint: --fresh would replace it
        ["--checkpoint", "o/run/sub/ckpt"],  # a new folder inside a run folder
    ],
)
def test_checkpoints_outside_run_folders_and_only_over_checkpoints(project: Path, args: list[str]) -> None:
    before = listing(project)
    err = refused(["train", "--out", "o/r", *args, *QUICK])
    assert "--checkpoint" in err
    assert listing(project) == before


@pytest.mark.parametrize("out", ["", ".", "/", "..", "o/..", "link", "mine", "o/run/sub", "fifo", "notes.txt"])
def test_out_must_be_a_run_folder_of_its_own(project: Path, out: str) -> None:
    (project / "link").symlink_to(project / "o", target_is_directory=True)
    (project / "mine").mkdir()
    (project / "mine" / "thesis.tex").write_text("x")
    os.mkfifo(project / "fifo")
    before = listing(project)
    err = refused(["train", "--out", out, *QUICK])
    assert err.startswith("tree-es train: error: --out ")
    assert listing(project) == before


def test_a_second_run_on_the_same_checkpoint_is_refused(project: Path) -> None:
    code = (
        "import time; from tree_es.validate import RunLock\n"
        "with RunLock('o/other', 'shared.ckpt'):\n    print('locked', flush=True); time.sleep(30)\n"
    )
    holder = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True, cwd=project)
    try:
        assert holder.stdout.readline().strip() == "locked"  # type: ignore[union-attr]
        err = refused(["train", "--out", "o/r", "--checkpoint", "shared.ckpt", *QUICK])
        assert f"another training run writes this checkpoint (shared.ckpt) (pid {holder.pid} on" in err
    finally:
        holder.kill()
        holder.wait()


# ---- a finished run folder is never overwritten in place ------------------------------------------
def test_a_finished_run_is_refused_and_fresh_replaces_it_whole(project: Path) -> None:
    before = listing(project)
    err = refused(["train", "--out", "o/run", *QUICK])
    assert "holds a finished run (run.json)" in err and "--fresh" in err
    assert listing(project) == before
    code, err = run(["train", "--out", "o/run", "--fresh", *QUICK, "--seed", "5"])
    assert code == 0, err
    assert read_run_record(project / "o" / "run")["seed"] == 5  # type: ignore[index]
    assert sorted(p.name for p in (project / "o").iterdir()) == [
        ".run.checkpoint.pkl.lock",
        ".run.lock",
        "run",
    ]  # no live, previous or temporary folder left


def _quiet_record(folder: Path) -> dict:
    """run.json without what differs between an interrupted and an uninterrupted run: wall
    clock, the machine, the generation it was resumed from, the other files' digests and its own
    (log.csv has wall columns; the files are compared by `same_run`)."""
    record = json.loads((folder / "run.json").read_text())
    for key in (*WALL_COLUMNS, "machine", "resumed_from_generation", "files", "digest"):
        record.pop(key, None)
    return record


def _signal_once(monkeypatch: pytest.MonkeyPatch, module: object, name: str, when: object = None) -> list[int]:
    """Make `module.name` send this process SIGTERM once, before it runs (if `when(args)`);
    the returned list is non-empty once it did (then the wrapper only calls through)."""
    real = getattr(module, name)
    sent: list[int] = []

    def wrapped(*args: object, **kw: object) -> object:
        if not sent and (when is None or when(args)):  # type: ignore[operator]
            sent.append(1)
            os.kill(os.getpid(), signal.SIGTERM)
        return real(*args, **kw)

    monkeypatch.setattr(module, name, wrapped)
    return sent


def test_sigterm_in_the_final_test_episodes_resumes_into_the_same_files(
    project: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from tree_es import finish

    args = [*QUICK, "--test-episodes", "20", "--seed", "3"]
    assert run(["train", "--out", "o/ref", *args])[0] == 0
    sent = _signal_once(monkeypatch, finish, "episode_seeds", when=lambda a: a[1] == "test")
    code, err = run(["train", "--out", "o/r", *args])
    assert sent and code == 130, err
    assert (
        len(err.strip().splitlines()) == 1 and "during the final test episodes" in err and "o/r.checkpoint.pkl" in err
    )
    assert not (project / "o" / "r" / "run.json").exists() and (project / "o" / "r.checkpoint.pkl").exists()
    code, err = run(["train", "--out", "o/r", *args])
    assert code == 0, err
    same_run(project / "o" / "ref", project / "o" / "r")
    assert _quiet_record(project / "o" / "ref") == _quiet_record(project / "o" / "r")
    assert not (project / "o" / "r.checkpoint.pkl").exists()


def test_sigterm_in_the_final_write_keeps_the_finished_run_and_resumes(
    project: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    args = [*QUICK, "--seed", "4"]
    assert run(["train", "--out", "o/ref", *args])[0] == 0
    old = listing(project / "o" / "run")
    sent = _signal_once(monkeypatch, safeio, "write_new")
    code, err = run(["train", "--out", "o/run", "--fresh", *args])
    assert sent and code == 130, err
    assert "run the same command again without --fresh to resume" in err
    assert listing(project / "o" / "run") == old  # the finished run, as it was
    assert not [p for p in (project / "o").iterdir() if ".new-" in p.name]  # .live- keeps its progress.json
    code, err = run(["train", "--out", "o/run", *args])  # resumes the retrain (its checkpoint)
    assert code == 0, err
    same_run(project / "o" / "ref", project / "o" / "run")
    assert _quiet_record(project / "o" / "ref") == _quiet_record(project / "o" / "run")


def test_sigterm_during_the_checks_writes_nothing(project: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from tree_es import search

    before = listing(project)
    _signal_once(monkeypatch, search, "check_run_paths")
    code, err = run(["train", "--out", "o/r", *QUICK])
    assert code == 130 and err.strip() == (
        "tree-es train: stopped by signal 15 before training started; nothing was written"
    ), err
    assert listing(project) == before


def test_kill_9_during_a_fresh_retrain_leaves_the_old_run_or_the_new_one(project: Path) -> None:
    """SIGKILL at random moments of a --fresh retrain into a finished folder: after each kill
    the folder is the old run, verified by `tree-es evaluate`, or the new one, complete."""
    args = [*QUICK, "--max-generations", "30", "--test-episodes", "10", "--seed", "9"]

    def command(out: str) -> list[str]:
        return [sys.executable, "-m", "tree_es.cli", "train", "--out", out, "--fresh", *args]

    old = json.loads((project / "o" / "run" / "run.json").read_text())
    start = time.monotonic()
    subprocess.run(command("o/new"), cwd=project, check=True, capture_output=True, timeout=300)
    took = time.monotonic() - start  # the whole run, from the start of the process
    new = json.loads((project / "o" / "new" / "run.json").read_text())
    assert new["seed"] != old["seed"]
    for delay in sorted(random.Random(0).uniform(0.5, took) for _ in range(4)):
        proc = subprocess.Popen(command("o/run"), cwd=project, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(delay)
        proc.kill()
        proc.wait()
        code, err = run(["evaluate", "o/run/tree.json", "--episodes", "1"])  # checks the digests
        assert code == 0, err
        record = read_run_record(project / "o" / "run")
        assert record is not None and record["seed"] in (old["seed"], new["seed"])
        assert all((project / "o" / "run" / name).is_file() for name in record["files"])
    code, err = run(["train", "--out", "o/run", "--fresh", *args])
    assert code == 0, err
    same_run(project / "o" / "new", project / "o" / "run")


# ---- bounds on every number ------------------------------------------------------------------------
def _beyond(s: Spec) -> list[str]:
    """Values of a numeric setting at and past its extremes that it refuses, as command-line text."""
    values = ["1e308", "-1e308", "inf", "-inf", "nan", "1e-320", str(2**64), str(10**30), "-1", "0"]
    for bound in (s.le, s.ge, s.gt):
        if bound is not None:
            values += [repr(bound * 10), repr(bound + 1), repr(bound / 10), repr(bound - 1)]
            values += [str(int(bound) + 1), str(int(bound) - 1)]
    if s.kind == "sizes":
        values = ["0", "100000,100000", f"16,{int(s.le or 0) + 1}", str(2**64), "-1"]

    def refused_by_spec(text: str) -> bool:
        try:
            return s.problem(s.normalize(s.parse(text))) is not None
        except ValueError:
            return True

    return [v for v in dict.fromkeys(values) if refused_by_spec(v)]


NUMBERS = {s.name: _beyond(s) for s in specs().values() if s.kind in ("int", "float", "sizes")}


@FAST
@given(data=st.data(), name=st.sampled_from(sorted(NUMBERS)))
def test_numbers_past_their_bounds_are_refused_before_anything(project: Path, data: st.DataObject, name: str) -> None:
    value = data.draw(st.sampled_from(NUMBERS[name]))
    before = listing(project)
    err = refused(["train", "--out", "o/r", *QUICK, "--" + name.replace("_", "-"), value])
    assert name.replace("_", "-") in err or name in err or "both 0" in err, err
    assert listing(project) == before


@FAST
@given(
    hidden=st.lists(st.integers(1024, 4096), min_size=2, max_size=4),
    popsize=st.sampled_from(["0", "10000"]),
)
def test_populations_that_do_not_fit_in_memory_are_refused(project: Path, hidden: list[int], popsize: str) -> None:
    before = listing(project)
    args = [*QUICK, "--model", "mlp", "--hidden", ",".join(map(str, hidden)), "--popsize", popsize]
    err = refused(["train", "--out", "o/r", *args])
    assert "GiB a run may use here" in err
    assert listing(project) == before


@FAST
@given(popsize=st.integers(5000, 10000), episodes=st.integers(500, 1000))
def test_generations_that_would_take_hours_are_refused(project: Path, popsize: int, episodes: int) -> None:
    args = [*QUICK, "--popsize", str(popsize), "--episodes", str(episodes)]
    err = refused(["train", "--out", "o/r", *args])
    assert "could take" in err and "env steps" in err


@pytest.mark.parametrize(
    "extreme",
    [
        ["--sigma0", "10000"],
        ["--sigma0", "1e-12"],
        ["--init-scale", "10000", "--obs-scaling", "running"],
        ["--growth-sigma", "10000", "--patience", "1", "--max-generations", "4"],
        ["--growth-sigma", "1e-300", "--patience", "1", "--max-generations", "4"],
        ["--seed", str(2**63 - 1)],
    ],
)
def test_numbers_at_their_extremes_train(project: Path, extreme: list[str]) -> None:
    code, err = run(["train", "--out", "o/r", *QUICK, *extreme])
    assert code == 0, err
    assert read_run_record(project / "o" / "r") is not None
