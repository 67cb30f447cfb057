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

from .reads import (
    CHECKPOINT_BYTES,
    CONFIG_BYTES,
    KEY_BYTES_MAX,
    MAX_DEPTH,
    MAX_DIGITS,
    MAX_YAML_NODES,
    MODEL_BYTES,
    PROGRESS_BYTES,
    RUN_FILE_BYTES,
    RUN_RECORD_BYTES,
    TABLE_BYTES,
    ReadError,
    check_shape,
    decode,
    load_json,
    load_yaml,
    parse_json,
    parse_yaml,
    printable,
    read_bytes,
    read_text,
)
from .writes import (
    RUN_FOLDER_FILES,
    RUN_MARKERS,
    TEMP_MARK,
    check_output_file,
    check_target,
    ensure_folder,
    exchange,
    is_file,
    is_folder,
    is_run_folder,
    is_temp_name,
    kind,
    lstat,
    make_folder,
    move_folder,
    open_append,
    open_lock,
    refuse_inside_run_folder,
    refuse_same_file,
    remove_folder,
    run_folder_of,
    same_file,
    temp_path,
    write_atomic,
    write_new,
)

__all__ = [
    "CHECKPOINT_BYTES",
    "CONFIG_BYTES",
    "KEY_BYTES_MAX",
    "MAX_DEPTH",
    "MAX_DIGITS",
    "MAX_YAML_NODES",
    "MODEL_BYTES",
    "PROGRESS_BYTES",
    "RUN_FILE_BYTES",
    "RUN_FOLDER_FILES",
    "RUN_MARKERS",
    "RUN_RECORD_BYTES",
    "ReadError",
    "TABLE_BYTES",
    "TEMP_MARK",
    "check_output_file",
    "check_shape",
    "check_target",
    "decode",
    "ensure_folder",
    "exchange",
    "is_file",
    "is_folder",
    "is_run_folder",
    "is_temp_name",
    "kind",
    "load_json",
    "load_yaml",
    "lstat",
    "make_folder",
    "move_folder",
    "open_append",
    "open_lock",
    "parse_json",
    "parse_yaml",
    "printable",
    "read_bytes",
    "read_text",
    "refuse_inside_run_folder",
    "refuse_same_file",
    "remove_folder",
    "run_folder_of",
    "same_file",
    "temp_path",
    "write_atomic",
    "write_new",
]
