"""The BLAS/OpenMP thread pools of a deployed process (agent, server): one thread each.

An agent does 6x6 Kalman algebra and a small MLP per decision; a swarm runs one agent per
UAV plus the server on a few cores. A multi-threaded BLAS pool in each of them (OpenBLAS
spawns one thread per core by default) makes dozens of spinning threads fight over the
cores for work a single thread does in microseconds: issue 15 measured the worst agent's
decision p99 at 150 ms with the default pools and 21 ms with one thread each.

:func:`pin_single_thread` sets the variables the BLAS and OpenMP runtimes read when they
load (``OPENBLAS_NUM_THREADS``, ``OMP_NUM_THREADS``, ``MKL_NUM_THREADS``, ...), whatever the
user's shell says, and, for runtimes that are already loaded (numpy imported first, as in a
test that calls the command in-process), calls their own ``*_set_num_threads`` through
ctypes, which is what threadpoolctl does (without the dependency). :func:`blas_thread_counts`
reads the pools back from the loaded libraries, for the agent's summary record.
"""

from __future__ import annotations

import _ctypes
import ctypes
import logging
import os
from pathlib import Path

log = logging.getLogger(__name__)

#: The variables BLAS / OpenMP runtimes read at load time.
THREAD_ENV_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "BLIS_NUM_THREADS",
                   "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS")

#: (get, set) symbol names of the runtimes' thread controls, as threadpoolctl lists them
#: (OpenBLAS plain, 64-bit suffixed, and the scipy-openblas builds numpy and scipy wheels ship).
_CONTROLS = (
    ("scipy_openblas_get_num_threads64_", "scipy_openblas_set_num_threads64_"),
    ("scipy_openblas_get_num_threads", "scipy_openblas_set_num_threads"),
    ("openblas_get_num_threads64_", "openblas_set_num_threads64_"),
    ("openblas_get_num_threads", "openblas_set_num_threads"),
    ("omp_get_max_threads", "omp_set_num_threads"),
    ("MKL_Get_Max_Threads", "MKL_Set_Num_Threads"),
)
_LIB_HINTS = ("blas", "omp", "mkl")


def _loaded_libraries() -> list[Path]:
    """Shared objects of this process whose file name looks like a BLAS or OpenMP runtime."""
    try:
        lines = Path("/proc/self/maps").read_text().splitlines()
    except OSError:  # not Linux: the environment variables are all we can do
        return []
    paths = {line.split()[-1] for line in lines if "/" in line and ".so" in line}
    names = (Path(p) for p in paths)  # the runtimes themselves, not the Python modules linking them
    return sorted(p for p in names if p.name.startswith("lib") and any(h in p.name.lower() for h in _LIB_HINTS))


def _controls(path: Path) -> list[tuple[str, _ctypes.CFuncPtr, _ctypes.CFuncPtr]]:
    try:
        lib = ctypes.CDLL(str(path), mode=os.RTLD_NOLOAD | os.RTLD_GLOBAL)
    except OSError:
        return []
    found = []
    for get_name, set_name in _CONTROLS:
        getter, setter = getattr(lib, get_name, None), getattr(lib, set_name, None)
        if getter is not None and setter is not None:
            found.append((get_name, getter, setter))
    return found


def pin_single_thread(threads: int = 1) -> None:
    """Give this process's BLAS/OpenMP pools ``threads`` threads: the environment variables
    for runtimes not loaded yet (call it before numpy is imported), and the runtimes' own
    setters for those already loaded."""
    for name in THREAD_ENV_VARS:
        os.environ[name] = str(threads)
    for path in _loaded_libraries():
        for name, _getter, setter in _controls(path):
            setter(ctypes.c_int(threads))
            log.debug("%s: %s set to %d threads", path.name, name, threads)


def blas_thread_counts() -> dict[str, int]:
    """``{library file name: threads}`` of every loaded BLAS/OpenMP runtime (empty off Linux)."""
    counts: dict[str, int] = {}
    for path in _loaded_libraries():
        for _name, getter, _setter in _controls(path):
            counts[path.name] = int(getter())
            break
    return counts
