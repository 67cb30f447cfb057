"""Files as data: bounded reads of regular files, parsed without running anything.

Every file whose content comes from outside the code (model files, run folders, progress
files, config files, checkpoints, experiments tables) is read through here: `read_bytes`
refuses what is not a regular file (a device such as /dev/zero, a FIFO that would block, a
folder) and a file over its kind's size limit, reading at most limit + 1 bytes whatever the
file claims; `load_json` and `load_yaml` bound what a parse may build (integer digits,
nesting, YAML aliases). Every refusal is a `ReadError` (a `ConfigError`: one line naming the
file, exit 2 from the command line). `printable` is the one escape of text from such files
before it reaches a terminal.

Files tree-es creates stay where they are named, and are only ever regular files.

Every file the tool writes (the run folder's files, its lock and temporary folders, the live
`log.csv` and `progress.json`, checkpoints, `evaluate --csv`) goes through the functions
below. A final path that is a symlink, a folder, a FIFO, a device or a socket is refused
before anything is written (`lstat`, never following a link); temporary files are created
with `O_EXCL | O_NOFOLLOW` under names of their own and renamed over the final path, which
is checked again just before the rename; folders the tool creates are made with `mkdir`
(which fails on anything already there), and only real folders are ever removed. An
output inside a run folder, or one that names an input of the same command, is refused
(`refuse_inside_run_folder`, `refuse_same_file`). Every refusal is a `ConfigError`: one
line naming the path, exit 2 from the command line.
"""

from __future__ import annotations

import ctypes
import errno
import functools
import json
import os
import secrets
import shutil
import stat
from pathlib import Path
from typing import IO, Any

from .config import ConfigError

# ---- reads ----

#: size limits per kind of file, in bytes (a run's own files are far smaller)
MODEL_BYTES = 16 * 2**20
RUN_RECORD_BYTES = 2**20
RUN_FILE_BYTES = 256 * 2**20  # log.csv, eval.csv
PROGRESS_BYTES = 2**20
CONFIG_BYTES = 2**20
TABLE_BYTES = 16 * 2**20
CHECKPOINT_BYTES = 2 * 2**30
KEY_BYTES_MAX = 4096  # the checkpoint key (32 random bytes)
#: digits an integer in a JSON file may have (Python refuses more than 4300 with a ValueError)
MAX_DIGITS = 100
#: nesting depth of JSON and YAML data (a tree of depth 90 nests about 190 levels)
MAX_DEPTH = 200
#: values (scalars, lists, mappings) a YAML config file may hold
MAX_YAML_NODES = 100_000


class ReadError(ConfigError):
    """A data file cannot be read safely; the message names the file and the problem."""


_KINDS = (
    (stat.S_ISDIR, "a folder"),
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
    (stat.S_ISLNK, "a symbolic link"),
)


def _a(what: str) -> str:
    return ("an " if what[:1] in "aeiou" else "a ") + what


def _kind(mode: int) -> str:
    return next((name for test, name in _KINDS if test(mode)), "not a regular file")


def read_bytes(path: str | Path, limit: int, what: str = "file", follow: bool = True) -> bytes:
    """The content of the regular file `path`, at most `limit` bytes; ReadError otherwise.

    Devices, FIFOs, sockets and folders are refused before a byte is read (opened with
    O_NONBLOCK, so a FIFO cannot hang the open); with `follow=False` a symbolic link is
    refused too (O_NOFOLLOW), for files that live inside a folder tree-es wrote.
    """
    path = Path(path)
    flags = os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0) | (0 if follow else os.O_NOFOLLOW)
    try:
        before = os.stat(path, follow_symlinks=follow)
        if not stat.S_ISREG(before.st_mode):
            raise ReadError(f"{path}: {_kind(before.st_mode)}, not a regular file; expected {_a(what)}")
        fd = os.open(path, flags)
    except FileNotFoundError:
        raise ReadError(f"{path}: no such file; expected {_a(what)}") from None
    except OSError as err:
        if not follow and err.errno == errno.ELOOP:  # the last component is a symbolic link
            raise ReadError(f"{path}: a symbolic link, not a regular file; expected {_a(what)}") from None
        raise ReadError(f"{path}: cannot read it ({err.strerror})") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):  # replaced between the stat and the open
            raise ReadError(f"{path}: {_kind(st.st_mode)}, not a regular file; expected {_a(what)}")
        if st.st_size > limit:
            raise ReadError(f"{path}: {st.st_size:,} bytes, more than {_a(what)} may have ({limit:,})")
        chunks, size = [], 0
        while size <= limit:
            chunk = os.read(fd, min(2**20, limit + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
        if size > limit:
            raise ReadError(f"{path}: more than {limit:,} bytes, more than {_a(what)} may have")
        return b"".join(chunks)
    except OSError as err:
        raise ReadError(f"{path}: cannot read it ({err.strerror})") from None
    finally:
        os.close(fd)


def decode(data: bytes, path: str | Path, what: str = "file") -> str:
    """UTF-8 text (a byte-order mark allowed); ReadError naming the line of a bad byte."""
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        line = data[: err.start].count(b"\n") + 1
        raise ReadError(
            f"{path}, line {line}: not UTF-8 text (byte {data[err.start]:#04x}); save the {what} as UTF-8"
        ) from None


def read_text(path: str | Path, limit: int, what: str = "file", follow: bool = True) -> str:
    """`read_bytes` decoded as UTF-8 (see `decode`)."""
    return decode(read_bytes(path, limit, what, follow), path, what)


def _bounded_int(text: str) -> int:
    digits = len(text.lstrip("-"))
    if digits > MAX_DIGITS:
        raise ValueError(f"an integer of {digits} digits (at most {MAX_DIGITS})")
    return int(text)


def parse_json(text: str, where: str, what: str = "JSON file") -> Any:
    """JSON text as data, refused with a ReadError naming `where` when it is malformed, has an
    integer of more than MAX_DIGITS digits, or nests deeper than MAX_DEPTH."""
    try:
        data = json.loads(text, parse_int=_bounded_int)
    except json.JSONDecodeError as err:
        raise ReadError(f"{where}: not valid JSON (truncated?): {err.msg} at line {err.lineno}") from None
    except RecursionError:
        raise ReadError(f"{where}: nested too deeply to be {_a(what)}") from None
    except ValueError as err:
        raise ReadError(f"{where}: not {_a(what)}: {_first_line(err)}") from None
    check_shape(data, where, what)
    return data


def load_json(path: str | Path, limit: int, what: str = "JSON file", follow: bool = True) -> Any:
    """The JSON data in `path` (`read_text`, then `parse_json`)."""
    return parse_json(read_text(path, limit, what, follow), str(path), what)


def check_shape(data: Any, where: str, what: str = "file", max_nodes: int | None = None) -> int:
    """The number of values in `data`; ReadError if it nests deeper than MAX_DEPTH or holds
    more than `max_nodes` values (each shared value counted every time it is reached, which
    is what a reader walking it would do)."""
    count, stack = 0, [(data, 1)]
    while stack:
        value, depth = stack.pop()
        count += 1
        if max_nodes is not None and count > max_nodes:
            raise ReadError(f"{where}: more than {max_nodes:,} values (YAML aliases expanding?); not {_a(what)}")
        if isinstance(value, (dict, list, tuple)):
            if depth > MAX_DEPTH:
                raise ReadError(f"{where}: nested more than {MAX_DEPTH} levels deep; not {_a(what)}")
            items = value.values() if isinstance(value, dict) else value
            stack.extend((v, depth + 1) for v in items)
            if isinstance(value, dict):
                stack.extend((k, depth + 1) for k in value if isinstance(k, (tuple, list)))
    return count


def _yaml_loader() -> type:
    import yaml

    class Loader(yaml.SafeLoader):
        """PyYAML's SafeLoader without aliases: config files need none, and an alias bomb
        (each alias a list of the previous one) would expand to billions of values."""

        def compose_node(self, parent: Any, index: Any) -> Any:
            if self.check_event(yaml.AliasEvent):
                event = self.peek_event()
                raise yaml.composer.ComposerError(
                    None, None, f"an alias (*{event.anchor}); config files may not use aliases", event.start_mark
                )
            return super().compose_node(parent, index)

    return Loader


def parse_yaml(text: str, where: str, what: str = "config file") -> Any:
    """YAML text as data: PyYAML's safe subset without aliases, at most MAX_YAML_NODES values
    nested at most MAX_DEPTH deep; ReadError naming `where` otherwise."""
    import yaml

    try:
        data = yaml.load(text, Loader=_yaml_loader())  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        at = f" at line {mark.line + 1}" if mark is not None else ""
        problem = getattr(err, "problem", None) or _first_line(err)
        raise ReadError(f"{where}: not a YAML {what}: {problem}{at}") from None
    except RecursionError:
        raise ReadError(f"{where}: nested too deeply to be {_a(what)}") from None
    check_shape(data, where, what, MAX_YAML_NODES)
    return data


def load_yaml(path: str | Path, limit: int = CONFIG_BYTES, what: str = "config file") -> Any:
    """The YAML (or JSON) data in `path` (`read_text`, then `parse_yaml`)."""
    return parse_yaml(read_text(path, limit, what), str(path), what)


def _first_line(err: BaseException) -> str:
    lines = str(err).strip().splitlines()
    return lines[0][:200] if lines else type(err).__name__


def printable(text: Any) -> str:
    """`text` with every control or other non-printable character escaped as Python writes it
    (``\\x1b``, ``\\n``, ``\\u202e``): names from a data file reach the terminal as text,
    never as escape sequences."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in str(text))


# ---- writes ----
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
