"""Writes: every file and folder tree-es creates, regular and where it is named (see the package)."""

from __future__ import annotations

import ctypes
import errno
import functools
import os
import secrets
import shutil
import stat
from pathlib import Path
from typing import IO, Any

from ..spec import ConfigError

#: what a run folder may hold (its files, and the live progress file while it trains)
RUN_FOLDER_FILES = ("log.csv", "tree.json", "eval.csv", "run.json", "progress.json")
#: files that make a folder a run folder (finished, or training)
RUN_MARKERS = ("run.json", "progress.json")
#: the part of a temporary file's name that marks it as one of tree-es's
TEMP_MARK = ".tmp-"

_NEW = os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC
_EXISTING = os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC  # NONBLOCK: a FIFO must not hang the open


def kind(mode: int) -> str:
    """What a file mode is, in words: file, folder, symlink, FIFO, device or socket."""
    if stat.S_ISREG(mode):
        return "file"
    if stat.S_ISDIR(mode):
        return "folder"
    if stat.S_ISLNK(mode):
        return "symlink"
    if stat.S_ISFIFO(mode):
        return "FIFO"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "device"
    return "socket" if stat.S_ISSOCK(mode) else "special file"


def lstat(path: Path) -> os.stat_result | None:
    """The path's own status (a symlink is not followed), or None when nothing is there."""
    try:
        return os.lstat(path)
    except FileNotFoundError:
        return None
    except NotADirectoryError:
        return None


def is_file(path: Path) -> bool:
    """Whether `path` itself is a regular file (a symlink to one is not)."""
    st = lstat(path)
    return st is not None and stat.S_ISREG(st.st_mode)


def is_folder(path: Path) -> bool:
    """Whether `path` itself is a real folder (a symlink to one is not)."""
    st = lstat(path)
    return st is not None and stat.S_ISDIR(st.st_mode)


def check_target(path: Path, what: str = "") -> None:
    """Refuse a path to write unless nothing or a regular file is there.

    `what` (e.g. ``--csv``) starts the message."""
    st = lstat(path)
    if st is not None and not stat.S_ISREG(st.st_mode):
        prefix = f"{what} " if what else ""
        raise ConfigError(
            f"{prefix}{path}: is a {kind(st.st_mode)}, not a regular file; tree-es writes only regular files "
            "and never through a link; choose another path or remove it"
        )


def temp_path(path: Path) -> Path:
    """A fresh hidden name beside `path` for a temporary file (pid and random digits)."""
    path = Path(path)
    return path.with_name(f".{path.name}{TEMP_MARK}{os.getpid()}-{secrets.token_hex(4)}")


def is_temp_name(name: str) -> bool:
    """Whether a file name is one `temp_path` makes."""
    return name.startswith(".") and TEMP_MARK in name


def write_new(path: Path, data: str | bytes, *, fsync: bool = False) -> None:
    """Create `path` (refused if anything is there, a dangling symlink included) holding `data`;
    a failed write removes the file it created."""
    raw = data.encode() if isinstance(data, str) else data
    fd = os.open(path, _NEW, 0o644)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(raw)
            f.flush()
            if fsync:
                os.fsync(f.fileno())
    except BaseException:
        os.unlink(path)
        raise


def write_atomic(path: Path, data: str | bytes, *, what: str = "", fsync: bool = False) -> None:
    """Replace the regular file `path` (or create it) by `data` at once: a temporary file
    beside it, then a rename; nothing is left behind on failure (e.g. a full disk)."""
    path = Path(path)
    check_target(path, what)
    ensure_folder(path.parent)
    tmp = temp_path(path)
    write_new(tmp, data, fsync=fsync)
    try:
        check_target(path, what)  # again: the final path may have changed while writing
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def open_append(path: Path, what: str = "") -> IO[str]:
    """The regular file `path` opened to append text (a symlink or other kind refused)."""
    check_target(path, what)
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | _EXISTING)
    _check_open(fd, path, what)
    return os.fdopen(fd, "a", newline="")


def open_lock(path: Path, what: str = "") -> int:
    """A descriptor of the lock file `path` (created if absent) to `flock`; a symlink, FIFO,
    device or folder there is refused without being opened for writing."""
    check_target(path, what)
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | _EXISTING, 0o644)
    except OSError as err:
        if err.errno in (errno.ELOOP, errno.EISDIR, errno.ENXIO):
            check_target(path, what)  # replaced since the check: name what is there now
        raise
    _check_open(fd, path, what)
    return fd


def _check_open(fd: int, path: Path, what: str) -> None:
    mode = os.fstat(fd).st_mode
    if not stat.S_ISREG(mode):
        os.close(fd)
        prefix = f"{what} " if what else ""
        raise ConfigError(f"{prefix}{path}: is a {kind(mode)}, not a regular file; choose another path or remove it")


def ensure_folder(folder: Path) -> None:
    """Create `folder` and its parents if need be; refuse a file (or other kind) in its place."""
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        st = lstat(folder)
        raise ConfigError(
            f"{folder}: is a {kind(st.st_mode) if st else 'file'}, not a folder; choose another path"
        ) from None


def make_folder(folder: Path) -> None:
    """Create the folder `folder` that tree-es owns (fails if anything is there)."""
    ensure_folder(Path(folder).parent)
    os.mkdir(folder)


def remove_folder(folder: Path) -> None:
    """Remove a folder tree-es left (a temporary or previous run folder); nothing if absent.

    Only a real folder is removed (its symlinks are removed, not followed); a symlink or
    any other kind of file at that name is refused, since tree-es never makes one there."""
    st = lstat(folder)
    if st is None:
        return
    if not stat.S_ISDIR(st.st_mode):
        raise ConfigError(
            f"{folder}: is a {kind(st.st_mode)} where tree-es keeps a folder of its own; remove it and "
            "run the command again"
        )
    shutil.rmtree(folder)


def move_folder(src: Path, dst: Path) -> None:
    """Rename the real folder `src` to `dst` (a symlink at `src` is refused, not followed)."""
    st = lstat(src)
    if st is None or not stat.S_ISDIR(st.st_mode):
        raise ConfigError(
            f"{src}: is a {kind(st.st_mode) if st else 'missing file'}, not a folder tree-es left; remove it and "
            "run the command again"
        )
    os.replace(src, dst)


@functools.cache
def _renameat2() -> Any:
    try:
        return ctypes.CDLL(None, use_errno=True).renameat2
    except (OSError, AttributeError):  # not Linux, or a C library without it
        return None


def exchange(a: Path, b: Path) -> bool:
    """Swap two existing paths in one step (Linux `renameat2` with RENAME_EXCHANGE), so that
    a kill leaves each name with either its old or its new content. False, with nothing
    changed, where the system or the file system cannot."""
    call = _renameat2()
    if call is None:
        return False
    at_fdcwd, rename_exchange = -100, 2
    if call(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.EOPNOTSUPP, errno.ENOTSUP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def is_run_folder(folder: Path) -> bool:
    """Whether `folder` is a run folder: a real folder holding run.json or progress.json."""
    return is_folder(folder) and any(lstat(Path(folder) / m) for m in RUN_MARKERS)


def run_folder_of(path: Path) -> Path | None:
    """The run folder that `path` (a file or folder to write) would be inside, if any."""
    here = Path(os.path.abspath(path)).parent
    try:
        here = here.resolve()
    except OSError:
        pass
    for folder in (here, *here.parents):
        if is_run_folder(folder):
            return folder
    return None


def refuse_inside_run_folder(path: Path, what: str, fix: str) -> None:
    """Refuse an output inside a run folder, whose files are only published together."""
    folder = run_folder_of(path)
    if folder is not None:
        raise ConfigError(
            f"{what} {path}: is inside the run folder {folder}, whose files tree-es only publishes together "
            f"(checked by their digests); {fix}"
        )


def same_file(a: Path, b: Path) -> bool:
    """Whether two paths name the same file (the same inode, or the same resolved path)."""
    try:
        return os.path.samefile(a, b)
    except OSError:
        return Path(os.path.abspath(a)).resolve() == Path(os.path.abspath(b)).resolve()


def refuse_same_file(output: Path, inputs: dict[str, Path], what: str) -> None:
    """Refuse an output that names one of the command's inputs (`inputs`: role -> path)."""
    for role, path in inputs.items():
        if same_file(output, path):
            raise ConfigError(f"{what} {output}: is the {role} {path} this command reads; write it elsewhere")


def check_output_file(path: Path, what: str, inputs: dict[str, Path]) -> None:
    """Refuse an output file named by a user that tree-es may not write: not a file name in
    an existing folder, a symlink or other non-regular file, a file inside a run folder, or
    one of the command's `inputs`."""
    if str(path) in ("", ".") or path.name in ("", ".", "..") or is_folder(path) or not path.parent.is_dir():
        raise ConfigError(f"{what} {path}: expected a file name in an existing folder")
    check_target(path, what)
    refuse_inside_run_folder(path, what, "write it elsewhere")
    refuse_same_file(path, inputs, what)
