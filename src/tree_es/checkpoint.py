"""Checkpoints of a training run that a planted file cannot use to run code.

A checkpoint holds every field of the search's `State` (the loop's whole position,
pycma's `CMAEvolutionStrategy` included) so that a resumed run is bitwise equal to an
uninterrupted one. pycma documents no serialization of its strategy (about a hundred
attributes: the sampler, the step-size adaptation, the parameters, the best-so-far record,
...), and rebuilding it from the documented fields (mean, sigma, C, paths, counters) does not
reproduce it bit for bit. So the state is pickled, but the pickle is authenticated:

    b"tree-es checkpoint 2\\n" + header (one line of JSON) + b"\\n" + payload (pickle)

The header (plain JSON: format, package fingerprint, config fingerprint, payload length
and an HMAC-SHA256 of header and payload) is read and checked first. The key of the HMAC is
a random per-user secret, `~/.config/tree-es/checkpoint.key` (or under $XDG_CONFIG_HOME,
or the file named by $TREE_ES_KEY_FILE), created on first use with mode 0600, and shared
by every job that sees the same home folder (SLURM nodes). A file whose HMAC does not
verify (planted, corrupted, or from another account) is refused before a byte of its
payload is unpickled; so is one written by other code (`provenance.package_fingerprint`) or
for another config (named in the message, from the header alone).
"""

from __future__ import annotations

import dataclasses
import hashlib
import hmac
import json
import os
import pickle
import secrets
import time
from pathlib import Path
from typing import Any

from . import safeio
from .config import ConfigError, TrainConfig

MAGIC = b"tree-es checkpoint 2\n"
FORMAT = "tree-es/checkpoint"
VERSION = 2
KEY_BYTES = 32


class CheckpointMismatch(ConfigError):
    """A checkpoint belongs to another config or package, or is not authentic."""


def key_path() -> Path:
    """Where this user's checkpoint key lives."""
    if os.environ.get("TREE_ES_KEY_FILE"):
        return Path(os.environ["TREE_ES_KEY_FILE"])
    base = os.environ.get("XDG_CONFIG_HOME") or os.path.join(os.path.expanduser("~"), ".config")
    return Path(base) / "tree-es" / "checkpoint.key"


def _key(create: bool) -> bytes | None:
    """The HMAC key; created (0600) if `create` and absent, else None when absent."""
    from .safeio import KEY_BYTES_MAX, read_bytes

    path = key_path()
    if os.path.lexists(path):
        key = read_bytes(path, KEY_BYTES_MAX, "checkpoint key")
        if len(key) >= KEY_BYTES:
            return key
    if not create:
        return None
    try:
        path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o600)
        with os.fdopen(fd, "wb") as f:
            f.write(secrets.token_bytes(KEY_BYTES))
    except FileExistsError:  # another job created it first
        pass
    except OSError as err:
        raise ConfigError(f"checkpoint key {path}: cannot create it ({err.strerror}); set TREE_ES_KEY_FILE") from None
    return read_bytes(path, KEY_BYTES_MAX, "checkpoint key")


def _mac(key: bytes, header: dict[str, Any], payload: bytes) -> str:
    text = json.dumps({k: v for k, v in header.items() if k != "hmac"}, sort_keys=True).encode()
    return hmac.new(key, text + b"\0" + payload, hashlib.sha256).hexdigest()


def _package() -> str:
    from .provenance import package_fingerprint

    return package_fingerprint()


def state_fields(state: Any) -> dict[str, Any]:
    """Every field of a dataclass state, by name (so fields added later are saved too)."""
    return {f.name: getattr(state, f.name) for f in dataclasses.fields(state)}


def save_checkpoint(path: Path, config: TrainConfig, state: Any) -> None:
    """Write the state atomically (temporary file, fsync, rename; safeio: never through a
    symlink); no temporary file is left behind when writing fails (e.g. a full disk)."""
    path = Path(path)
    payload = pickle.dumps(state_fields(state), protocol=pickle.HIGHEST_PROTOCOL)
    header: dict[str, Any] = {
        "format": FORMAT,
        "version": VERSION,
        "package": _package(),
        "config": config.fingerprint(),
        "generation": int(getattr(state, "generation", 0)),
        "length": len(payload),
        "written": time.time(),
    }
    header["hmac"] = _mac(_key(create=True), header, payload)  # type: ignore[arg-type]
    data = MAGIC + json.dumps(header, sort_keys=True).encode() + b"\n" + payload
    safeio.write_atomic(path, data, what="--checkpoint", fsync=True)


def looks_like_checkpoint(path: Path) -> bool:
    """Whether the regular file `path` starts like a tree-es checkpoint (so replacing it loses
    no other file); only its first bytes are read, a symlink or other kind is not opened."""
    if not safeio.is_file(path):
        return False
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError:
        return False
    with os.fdopen(fd, "rb") as f:
        return f.read(len(MAGIC)) == MAGIC


def read_header(path: Path) -> tuple[dict[str, Any], bytes]:
    """The checkpoint's JSON header and its (unverified, never unpickled) payload bytes."""
    from .safeio import CHECKPOINT_BYTES, ReadError, read_bytes

    path = Path(path)
    fresh = f"move {path} away (or pass --fresh) to start over"
    try:
        data = read_bytes(path, CHECKPOINT_BYTES, "checkpoint")
    except ReadError as err:
        raise CheckpointMismatch(f"checkpoint {err}; {fresh}") from None
    if not data.startswith(MAGIC):
        raise CheckpointMismatch(f"{path} is not a tree-es checkpoint (of this format); {fresh}")
    line, _, payload = data[len(MAGIC) :].partition(b"\n")
    try:
        header = json.loads(line)
    except (ValueError, RecursionError):  # bad JSON or UTF-8, an integer of too many digits
        header = None
    if not isinstance(header, dict) or header.get("format") != FORMAT or header.get("length") != len(payload):
        raise CheckpointMismatch(f"checkpoint {path} is damaged (bad header or truncated); {fresh}")
    return header, payload


def load_checkpoint(path: Path, config: TrainConfig, state_type: type) -> Any:
    """The state in a checkpoint written by this package, for exactly this config, with this
    user's key; raises CheckpointMismatch (before unpickling anything) otherwise."""
    path = Path(path)
    payload = check_checkpoint(path, config)
    fields = pickle.loads(payload)
    names = {f.name for f in dataclasses.fields(state_type)}
    if not isinstance(fields, dict) or set(fields) != names:
        raise CheckpointMismatch(
            f"checkpoint {path} holds other state fields than this tree-es; move {path} away (or pass --fresh) "
            "to start over"
        )
    return state_type(**fields)


def check_checkpoint(path: Path, config: TrainConfig) -> bytes:
    """The verified (still pickled) payload of a checkpoint; raises CheckpointMismatch if it is
    not signed with this user's key, or was written by other code or for another config."""
    fresh = f"move {path} away (or pass --fresh) to start over"
    header, payload = read_header(path)
    key = _key(create=False)
    if (
        key is None
        or not isinstance(header.get("hmac"), str)
        or not hmac.compare_digest(header["hmac"], _mac(key, header, payload))
    ):
        raise CheckpointMismatch(
            f"checkpoint {path} is not signed with this user's key ({key_path()}): it was not written by "
            f"tree-es for you, and is not loaded; {fresh}"
        )
    if header.get("version") != VERSION or header.get("package") != _package():
        raise CheckpointMismatch(
            f"checkpoint {path} was written by other tree-es code (package {header.get('package')}, this is "
            f"{_package()}); {fresh}"
        )
    if header.get("config") != config.fingerprint():
        diff = config_diff(header.get("config"), config)
        raise CheckpointMismatch(f"checkpoint {path} belongs to another config (differs in: {diff}); {fresh}")
    return payload


def config_diff(fingerprint: Any, config: TrainConfig) -> str:
    """The keys in which a config fingerprint differs from `config`, comma-separated."""
    try:
        old = json.loads(fingerprint)
    except (TypeError, json.JSONDecodeError):
        return "unknown"
    if not isinstance(old, dict):
        return "unknown"
    return ", ".join(config.differs_from(old)) or "none"


def move_aside(path: Path) -> Path:
    """Rename a refused checkpoint to `<name>.refused-<time>` beside it (never deleted)."""
    path = Path(path)
    stamp = time.strftime("%Y%m%dT%H%M%S")
    target = path.with_name(f"{path.name}.refused-{stamp}")
    n = 1
    while safeio.lstat(target) is not None:
        n += 1
        target = path.with_name(f"{path.name}.refused-{stamp}-{n}")
    os.replace(path, target)
    return target
