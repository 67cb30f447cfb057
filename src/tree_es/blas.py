"""One BLAS thread in every process that trains or evaluates, so that a run's files do not
depend on how many threads its job was given (README, "Reproducibility").

OpenBLAS splits a matrix product over its threads, and the split changes the order of the
sums. pycma's covariance update then differs in the last bits and CMA-ES drifts apart
within a few generations: `walker_tree_constant/seed100` (207 weights) trained with
``OPENBLAS_NUM_THREADS=2`` and with 1 left generation 3 with 48,770 and 48,288 env steps.
Snakemake sets that variable to a job's `threads`, which is also its number of workers, so
before this module a 2-worker job and a 1-worker job of the same run wrote different files
(docs/decisions.md, "One BLAS thread"). `one_thread` pins the OpenBLAS libraries already
loaded (through their own ``*_set_num_threads``) and sets the environment for those loaded
later and for spawned workers; `info` is what run.json records.

The kernels OpenBLAS picks for the CPU (`core`, e.g. SkylakeX or Haswell) change the last
bits too, so results are identical across machines whose OpenBLAS picks the same core.
"""

from __future__ import annotations

import ctypes
import os
from functools import cache
from pathlib import Path
from typing import Any

THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
"""Variables BLAS libraries read when they load (spawned workers inherit them)."""

_PREFIXES = ("scipy_openblas_", "openblas_")  # numpy's wheels bundle scipy-openblas
_SUFFIXES = ("64_", "")  # the 64-bit-integer builds' symbol suffix


def _loaded_openblas() -> list[str]:
    """Files of the OpenBLAS libraries mapped into this process (Linux; empty elsewhere)."""
    try:
        lines = Path("/proc/self/maps").read_text().splitlines()
    except OSError:
        return []
    paths = {line.split(None, 5)[-1] for line in lines if "openblas" in line.lower() and " /" in line}
    return sorted(p for p in paths if Path(p).is_file())


def _symbol(lib: ctypes.CDLL, name: str) -> Any:
    """``<prefix><name><suffix>`` of `lib` (e.g. scipy_openblas_set_num_threads64_), or None."""
    for prefix in _PREFIXES:
        for suffix in _SUFFIXES:
            fn = getattr(lib, f"{prefix}{name}{suffix}", None)
            if fn is not None:
                return fn
    return None


@cache
def _library(path: str) -> ctypes.CDLL:
    return ctypes.CDLL(path)  # already mapped: the same handle, nothing is loaded twice


def one_thread() -> list[int]:
    """Pin BLAS to one thread in this process and in the processes it starts; returns the
    thread count each loaded OpenBLAS reports afterwards (empty when none was found)."""
    for var in THREAD_VARS:
        os.environ[var] = "1"
    import numpy  # noqa: F401  loads numpy's OpenBLAS (with the variables above) if not yet loaded

    counts = []
    for path in _loaded_openblas():
        lib = _library(path)
        setter, getter = _symbol(lib, "set_num_threads"), _symbol(lib, "get_num_threads")
        if setter is None:
            continue
        setter(1)
        counts.append(int(getter()) if getter is not None else 1)
    return counts


def info() -> dict[str, Any]:
    """The BLAS of this process as run.json records it: library file, kernel set, threads."""
    for path in _loaded_openblas():
        lib = _library(path)
        corename, getter = _symbol(lib, "get_corename"), _symbol(lib, "get_num_threads")
        if corename is None and getter is None:
            continue
        if corename is not None:
            corename.restype = ctypes.c_char_p
        return {
            "library": Path(path).name,
            "core": corename().decode() if corename is not None else None,
            "threads": int(getter()) if getter is not None else None,
        }
    return {"library": None, "core": None, "threads": None}
