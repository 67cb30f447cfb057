"""Checks at the edge, before any compute: where a run writes, who else writes there, and
which paths the pipeline may write at all.

`check_run_paths` refuses an output folder that is no run folder of its own (the current
folder, a symlink, a file, a folder of other files or inside a run folder, a finished run
unless retrained with --fresh), a checkpoint path that is not a file of its own (a folder,
a symlink, inside a run folder), and a disk without room for a checkpoint; `RunLock` is a
lock file beside the run folder and one beside its checkpoint (``.<name>.lock``, `fcntl`
locks released by the kernel when the process dies, even by SIGKILL) that refuses a second
writer with the first one's pid;
`check_under` refuses pipeline targets outside the project's output folders. Every failure
is a `ConfigError` (one line, exit 2 from the CLI) naming the path and the fix.
"""

from __future__ import annotations

import errno
import fcntl
import os
import resource
import shutil
import socket
import stat
import tempfile
from collections.abc import Iterable
from pathlib import Path
from types import TracebackType

from . import safeio
from .checkpoint import looks_like_checkpoint
from .config import ConfigError, TrainConfig
from .functions import FUNCTIONS
from .safeio import RUN_FOLDER_FILES

#: free space a run needs before it starts: checkpoints of the largest trees are a few MB
MIN_FREE_BYTES = 64 * 2**20


def _existing_ancestor(path: Path) -> Path:
    path = path.absolute()
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def _writable_folder(folder: Path, what: str, fix: str) -> None:
    """Refuse `folder` (created if need be) unless a file can be made in it."""
    base = _existing_ancestor(folder)
    if not base.is_dir():
        raise ConfigError(f"{what} {folder}: {base} is a file, not a folder; {fix}")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".tree-es-probe-"):
            pass
    except OSError as err:
        raise ConfigError(f"{what} {folder}: cannot write there ({err.strerror}); {fix}") from None


def _resolved(path: Path) -> Path:
    return Path(os.path.abspath(path)).resolve()


def check_out_name(out_dir: Path) -> None:
    """Refuse an --out that names no folder of its own: empty, the current folder, a parent
    of it or the root (a run folder is replaced whole, and its checkpoint is named after it)."""
    text = str(out_dir)
    cwd = Path.cwd().resolve()
    if text in ("", ".") or Path(text).name in ("", ".", "..") or _resolved(Path(text)) in (cwd, *cwd.parents):
        raise ConfigError(
            f"--out {text!r}: names the current folder, a parent of it or the root, not a run folder of its own "
            "(a run folder is replaced whole when the run finishes); give a new folder, e.g. runs/x"
        )


def check_out_path(out_dir: Path, *, fresh: bool = False, resuming: bool = False) -> None:
    """Refuse an --out that is no run folder of its own: empty, the current folder, a parent
    or the root; a symlink or other non-folder; a folder inside a run folder or holding other
    files than a run's; a finished run unless `fresh` (or `resuming` its retrain)."""
    fix = "choose another --out"
    check_out_name(out_dir)
    st = safeio.lstat(out_dir)
    if st is not None and stat.S_ISLNK(st.st_mode):
        raise ConfigError(
            f"--out {out_dir}: is a symlink; a run folder is replaced whole when the run finishes, so it must be "
            f"a real folder; {fix}"
        )
    if st is not None and not stat.S_ISDIR(st.st_mode):
        raise ConfigError(f"--out {out_dir}: is a {safeio.kind(st.st_mode)}, not a run folder; {fix}")
    safeio.refuse_inside_run_folder(out_dir, "--out", fix)
    if st is None:
        return
    other = sorted(
        p.name + ("" if safeio.is_file(p) else f" ({safeio.kind(os.lstat(p).st_mode)})")
        for p in out_dir.iterdir()
        if not (safeio.is_file(p) and (p.name in RUN_FOLDER_FILES or safeio.is_temp_name(p.name)))
    )
    if other:
        raise ConfigError(
            f"--out {out_dir}: holds other files than a run's ({', '.join(other[:3])}"
            f"{' ...' if len(other) > 3 else ''}), which the finished run would replace; choose an "
            "empty or new folder"
        )
    if (out_dir / "run.json").exists() and not (fresh or resuming):
        raise ConfigError(
            f"--out {out_dir}: holds a finished run (run.json); {fix}, or pass --fresh to train it again "
            "(the finished run stays until the new one is complete)"
        )


def check_checkpoint_path(checkpoint: Path, out_dir: Path, *, fresh: bool = False) -> None:
    """Refuse a checkpoint path that is not a regular file of its own: a folder, symlink or
    device; inside --out or any run folder; one of the names tree-es keeps beside the run
    folder; or, with `fresh` (which replaces it), a file that is not a tree-es checkpoint."""
    fix = "choose another --checkpoint"
    if checkpoint.is_dir():
        raise ConfigError(f"--checkpoint {checkpoint}: is a folder, not a file; {fix}")
    safeio.check_target(checkpoint, "--checkpoint")
    out, ckpt = _resolved(out_dir), _resolved(checkpoint)
    if out == ckpt or out in ckpt.parents:
        raise ConfigError(
            f"--checkpoint {checkpoint}: is inside --out {out_dir}, which is replaced whole when the run finishes; "
            f"{fix} (default: <out>.checkpoint.pkl beside it)"
        )
    if ckpt.parent == out.parent and ckpt.name.startswith(f".{out.name}."):
        raise ConfigError(f"--checkpoint {checkpoint}: is a name tree-es keeps for the run folder's lock; {fix}")
    safeio.refuse_inside_run_folder(checkpoint, "--checkpoint", fix)
    if fresh and safeio.is_file(checkpoint) and not looks_like_checkpoint(checkpoint):
        raise ConfigError(
            f"--checkpoint {checkpoint}: exists and is not a tree-es checkpoint, and --fresh would replace it; "
            f"{fix} or move it away"
        )


def check_own_names(out_dir: Path, checkpoint: Path) -> None:
    """Refuse what is not tree-es's own at the names it keeps beside a run folder: anything but
    a regular file at the lock files, anything but a real folder at a leftover temporary or
    previous run folder (records.PARTS); checked before anything is created."""
    from .records import PARTS

    for lock in (lock_path(out_dir), lock_path(checkpoint)):
        safeio.check_target(lock, "lock file")
    for part in PARTS:
        for leftover in sorted(out_dir.parent.glob(f".{out_dir.name}.{part}-*")):
            if not safeio.is_folder(leftover):
                st = os.lstat(leftover)
                raise ConfigError(
                    f"{leftover}: is a {safeio.kind(st.st_mode)} where tree-es keeps a folder of its own beside "
                    f"--out {out_dir}; remove it and run the command again"
                )


def check_run_paths(out_dir: Path, checkpoint: Path, min_free: int = MIN_FREE_BYTES, *, fresh: bool = False) -> None:
    """Refuse unusable output and checkpoint paths before training starts (`check_out_path`,
    `check_checkpoint_path`, `check_own_names`, a folder that cannot be written, too little
    free space); nothing is created before these checks pass."""
    out_dir, checkpoint = Path(out_dir), Path(checkpoint)
    check_out_path(out_dir, fresh=fresh, resuming=not fresh and safeio.is_file(checkpoint))
    check_checkpoint_path(checkpoint, out_dir, fresh=fresh)
    check_own_names(out_dir, checkpoint)
    _writable_folder(out_dir.parent, "--out", "choose another --out")
    _writable_folder(checkpoint.parent, "--checkpoint", "choose another --checkpoint")
    for folder in {out_dir.parent, checkpoint.parent}:
        free = shutil.disk_usage(_existing_ancestor(folder)).free
        if free < min_free:
            raise ConfigError(
                f"{folder}: only {free / 2**20:.0f} MB free, a run needs {min_free / 2**20:.0f} MB for its "
                "checkpoints and files; free some space"
            )


#: share of the machine's memory one run may plan to use (several runs share a node)
MEMORY_SHARE = 0.5
#: env steps one phase (a generation, a validation, the test) may plan to take: hours on one core
MAX_PHASE_STEPS = 10**9


def memory_limit() -> int:
    """Bytes this process may use: the least of physical memory, the cgroup's limit and the
    address-space limit."""
    limits = []
    try:
        limits.append(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, ValueError, OSError):
        pass
    try:
        text = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        if text.isdigit():
            limits.append(int(text))
    except OSError:
        pass
    soft = resource.getrlimit(resource.RLIMIT_AS)[0]
    if soft != resource.RLIM_INFINITY:
        limits.append(soft)
    return min(limits) if limits else 2**40


def max_weights(config: TrainConfig, n_inputs: int, n_outputs: int) -> int:
    """The most weights a run's model can reach: the mlp's, the linear node's, or the tree's
    at max_nodes (or its initial depth), each split n_inputs + 1 weights and each leaf its
    function's count."""
    if config.model == "mlp":
        sizes = (n_inputs, *config.hidden, n_outputs)
        return sum(o * (i + 1) for i, o in zip(sizes[:-1], sizes[1:]))
    if config.model == "linear":
        return n_outputs * (n_inputs + 1)
    nodes = max(config.max_nodes if config.grows else 1, 2 ** (config.init_depth + 1) - 1)
    leaves = (nodes + 1) // 2
    return (nodes - leaves) * (n_inputs + 1) + leaves * FUNCTIONS[config.leaf].weight_count(n_inputs, n_outputs)


def run_memory(config: TrainConfig, n_weights: int) -> int:
    """Bytes CMA-ES needs for `n_weights` weights: its population (sampled, mutated and
    scored copies, about 4 x popsize x n doubles) and its covariance, eigenvectors and their
    copies kept to undo a generation (about 6 x n^2 doubles)."""
    return 8 * (4 * config.cma_popsize(n_weights) * n_weights + 6 * n_weights**2)


def check_resources(config: TrainConfig, n_inputs: int, n_outputs: int, episode_steps: int | None) -> None:
    """Refuse a config whose run cannot fit this machine, before anything is written:
    population x weights and the covariance in memory (`run_memory`), and episodes x steps
    of one generation, validation or test in time (`MAX_PHASE_STEPS`)."""
    n = max_weights(config, n_inputs, n_outputs)
    need, limit = run_memory(config, n), int(memory_limit() * MEMORY_SHARE)
    if need > limit:
        raise ConfigError(
            f"config: {config.model} on {config.env} reaches {n:,} weights: CMA-ES's population "
            f"({config.cma_popsize(n):,} x {n:,} doubles) and covariance ({n:,}^2 doubles) need about "
            f"{need / 2**30:,.1f} GiB, more than the {limit / 2**30:,.1f} GiB a run may use here (half of the "
            "memory); use fewer hidden units, max_nodes or popsize"
        )
    steps = min(s for s in (config.nsteps, episode_steps) if s) if (config.nsteps or episode_steps) else None
    if steps is None:
        return
    phases = {
        "one generation (popsize x episodes": config.cma_popsize(n) * config.episodes,
        "one validation (2 x val_episodes": 2 * config.val_episodes,
        "the test (test_episodes": config.test_episodes,
    }
    for phase, episodes in phases.items():
        if episodes * steps > MAX_PHASE_STEPS:
            raise ConfigError(
                f"config: {phase} x {steps:,} steps per episode) could take {episodes * steps:,} env steps, "
                f"more than {MAX_PHASE_STEPS:,} (hours on one core); use fewer episodes or a smaller popsize"
            )


def lock_path(out_dir: Path) -> Path:
    """The lock file of a run folder (or of a checkpoint): ``.<name>.lock`` beside it."""
    out_dir = Path(out_dir)
    return out_dir.with_name(f".{out_dir.name}.lock")


class RunLock:
    """An exclusive lock on a run folder (and on its checkpoint, when given) for the life of
    one training process: a second run writing either is refused."""

    def __init__(self, out_dir: Path, checkpoint: Path | None = None) -> None:
        self.out_dir = Path(out_dir)
        self.path = lock_path(out_dir)
        self.paths = [self.path] + ([lock_path(checkpoint)] if checkpoint is not None else [])
        self.fds: list[int] = []

    @property
    def fd(self) -> int | None:
        """The descriptor of the run folder's lock, None when not held."""
        return self.fds[0] if self.fds else None

    def __enter__(self) -> RunLock:
        return self.acquire()

    def acquire(self) -> RunLock:
        """Take the lock(s), or raise ConfigError naming the process that holds one."""
        try:
            for path in self.paths:
                self.fds.append(self._take(path))
        except BaseException:
            self.release()
            raise
        return self

    def _take(self, path: Path) -> int:
        safeio.ensure_folder(path.parent)
        fd = safeio.open_lock(path, "lock file")
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as err:
            holder = os.read(fd, 200).decode(errors="replace").strip() or "another process"
            os.close(fd)
            if err.errno in (errno.EAGAIN, errno.EACCES):
                what = "folder" if path == self.path else f"checkpoint ({path.name[1:-5]})"
                raise ConfigError(
                    f"{self.out_dir}: another training run writes this {what} "
                    f"({holder}); wait for it to finish or stop it, or choose another --out"
                ) from None
            raise
        os.ftruncate(fd, 0)
        os.write(fd, f"pid {os.getpid()} on {socket.gethostname()}\n".encode())
        return fd

    def __exit__(self, kind: type[BaseException] | None, value: BaseException | None, tb: TracebackType | None) -> None:
        self.release()

    def release(self) -> None:
        """Give the lock up (closing the file releases it)."""
        while self.fds:
            os.close(self.fds.pop())  # releases the lock; the file stays (unlinking it would race)


def check_under(paths: Iterable[str], roots: Iterable[str], base: str | Path = ".") -> None:
    """Refuse any path that does not resolve to a place under one of `roots` (relative to
    `base`), e.g. a pipeline target built from a table value."""
    base = Path(base).resolve()
    allowed = [(base / r).resolve() for r in roots]
    bad = []
    for p in paths:
        resolved = (base / p).resolve()
        if not any(resolved == r or r in resolved.parents for r in allowed):
            bad.append(p)
    if bad:
        raise ConfigError(
            f"{len(bad)} output path(s) outside {', '.join(map(str, roots))}: {', '.join(bad[:3])}"
            + (" ..." if len(bad) > 3 else "")
            + "; check the table's names and env_kwargs"
        )
