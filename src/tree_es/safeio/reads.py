"""Reads of data files: regular files only, bounded in size, parsed with limits (see the package)."""

from __future__ import annotations

import errno
import json
import os
import stat
from pathlib import Path
from typing import Any

from ..spec import ConfigError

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
