"""One set of OpenBLAS kernels on every x86-64 machine with AVX2, so that a run retrains to
the same files on another CPU.

OpenBLAS picks its kernels for the CPU it finds (SkylakeX, Zen, Haswell, ...), and the
kernels sum in different orders: pycma's covariance update then differs in the last bits,
and CMA-ES drifts apart within a few generations. Every AVX2 CPU runs the Haswell kernels,
so `pin_kernels` asks OpenBLAS for them through ``OPENBLAS_CORETYPE``, which OpenBLAS reads
once, when numpy first loads it (spawned workers inherit the variable). It must therefore run
before numpy is imported: the package's ``__init__`` calls it. A value the user set is kept;
a CPU without AVX2 (or another architecture) keeps OpenBLAS's own choice. `tree_es.blas.info`
records the kernels a run used in run.json.
"""

from __future__ import annotations

import os
import platform
import sys

KERNELS = "Haswell"
"""The OpenBLAS core type every AVX2 machine runs."""


def _has_avx2() -> bool:
    try:
        with open("/proc/cpuinfo", encoding="ascii", errors="replace") as f:
            for line in f:
                if line.startswith("flags"):
                    return " avx2" in line and " fma" in line
    except OSError:
        pass
    return False


def pin_kernels() -> str | None:
    """Set ``OPENBLAS_CORETYPE`` to `KERNELS` where it applies and is not set; the value in
    effect (None: OpenBLAS chooses). Too late once numpy is loaded: then nothing changes."""
    if "OPENBLAS_CORETYPE" not in os.environ and "numpy" not in sys.modules:
        if platform.machine() in ("x86_64", "AMD64") and _has_avx2():
            os.environ["OPENBLAS_CORETYPE"] = KERNELS
    return os.environ.get("OPENBLAS_CORETYPE")
