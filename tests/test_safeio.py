"""tree_es.safeio: bounded reads of regular files, JSON and YAML parsed with limits, printable."""

from __future__ import annotations

import os
import re
import time
from pathlib import Path

import pytest

from tree_es import safeio
from tree_es.safeio import ReadError


def test_only_regular_files_within_their_limit_are_read(tmp_path: Path) -> None:
    (tmp_path / "f").write_bytes(b"12345")
    assert safeio.read_bytes(tmp_path / "f", 5) == b"12345"
    with pytest.raises(ReadError, match=r"5 bytes, more than a file may have \(4\)"):
        safeio.read_bytes(tmp_path / "f", 4)
    os.mkfifo(tmp_path / "fifo")
    (tmp_path / "link").symlink_to(tmp_path / "f")
    for path, message in (
        ("/dev/zero", "/dev/zero: a character device, not a regular file; expected a model file"),
        (tmp_path / "fifo", "a FIFO (named pipe), not a regular file"),
        (tmp_path, "a folder, not a regular file"),
        (tmp_path / "nothing", "no such file; expected a model file"),
    ):
        with pytest.raises(ReadError, match=re.escape(message)):
            safeio.read_bytes(path, 10, "model file")
    assert safeio.read_bytes(tmp_path / "link", 10) == b"12345"
    with pytest.raises(ReadError, match="a symbolic link, not a regular file"):
        safeio.read_bytes(tmp_path / "link", 10, follow=False)


def test_json_with_huge_integers_deep_nesting_or_bad_bytes_is_one_error(tmp_path: Path) -> None:
    cases = {
        b'{"a": ' + b"1" * 5000 + b"}": "not a JSON file: an integer of 5000 digits (at most 100)",
        b"[" * 100_000 + b"]" * 100_000: "nested too deeply to be a JSON file",
        b"[" * 300 + b"]" * 300: "nested more than 200 levels deep",
        b'{"a":\n "\xff"}': "line 2: not UTF-8 text (byte 0xff)",
        b'{"a": ': "not valid JSON (truncated?)",
    }
    for data, message in cases.items():
        (tmp_path / "x.json").write_bytes(data)
        with pytest.raises(ReadError, match=re.escape(message)):
            safeio.load_json(tmp_path / "x.json", 10**6)
    (tmp_path / "x.json").write_bytes(b'\xef\xbb\xbf{"a": [1, 2.5, null]}')
    assert safeio.load_json(tmp_path / "x.json", 100) == {"a": [1, 2.5, None]}


def test_a_yaml_alias_bomb_is_refused_at_once(tmp_path: Path) -> None:
    lines = ['a0: &a0 ["x", "x", "x", "x", "x", "x", "x", "x", "x", "x"]']
    lines += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 10)}]" for i in range(1, 9)]
    (tmp_path / "bomb.yaml").write_text("\n".join(lines) + "\n")
    start = time.monotonic()
    with pytest.raises(ReadError, match=r"an alias \(\*a0\); config files may not use aliases at line 2"):
        safeio.load_yaml(tmp_path / "bomb.yaml")
    assert time.monotonic() - start < 1
    (tmp_path / "ok.yaml").write_text("a: [1, 2]\nb: {c: true}\n")
    assert safeio.load_yaml(tmp_path / "ok.yaml") == {"a": [1, 2], "b": {"c": True}}
    with pytest.raises(ReadError, match="more than 100,000 values"):
        safeio.check_shape([[0] * 1000] * 200, "x", max_nodes=100_000)


def test_printable_escapes_control_characters() -> None:
    assert safeio.printable("a\x1b[31mb\nc\u202ed é") == "a\\x1b[31mb\\nc\\u202ed é"
