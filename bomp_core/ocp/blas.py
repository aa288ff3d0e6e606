"""CasADi's own OpenBLAS on one thread.

MUMPS, under IPOPT, hands BLAS dense blocks too small to share out, and OpenBLAS's idle worker
thread waits for the next one by spinning through the kernel: a stage-1 solve of 6 964 variables
took 1.4 s of wall time and 1.3 s of system time beside it, the second core busy for nothing. On
one thread the same solve takes the same wall time on half the CPU, and the second core is left to
the NLPs that load ahead of time and to the robot's other processes (docs/decisions.md, "OpenBLAS
on one thread"). OpenBLAS comes in with the ipopt plugin, so this is done once a solver is made;
a user who sets OPENBLAS_NUM_THREADS keeps their choice.
"""

from __future__ import annotations

import ctypes
import os

ENV_THREADS = "OPENBLAS_NUM_THREADS"
# The soname that CasADi's IPOPT and MUMPS link; numpy's OpenBLAS is another library.
CASADI_OPENBLAS = "libcasadi-tp-openblas.so.0"


def casadi_openblas() -> ctypes.CDLL | None:
    """CasADi's OpenBLAS if this process has loaded it, else None (never loads it)."""
    try:
        lib = ctypes.CDLL(CASADI_OPENBLAS, mode=os.RTLD_NOLOAD | os.RTLD_LAZY)
    except (OSError, AttributeError):  # not loaded; or no RTLD_NOLOAD on this platform
        return None
    ours = all(hasattr(lib, name) for name in ("openblas_set_num_threads", "openblas_get_num_threads"))
    return lib if ours else None


def blas_threads() -> int | None:
    """The threads CasADi's OpenBLAS runs on, None before it is loaded."""
    lib = casadi_openblas()
    return int(lib.openblas_get_num_threads()) if lib is not None else None


def single_threaded_blas() -> None:
    """Put CasADi's OpenBLAS, once loaded, on one thread, unless OPENBLAS_NUM_THREADS is set."""
    lib = casadi_openblas()
    if lib is not None and not os.environ.get(ENV_THREADS):
        lib.openblas_set_num_threads(1)
