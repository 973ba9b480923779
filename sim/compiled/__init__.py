"""Optional compiled (numba) backend of :class:`sim.env.SearchEnv`, and the choice of backend.

One env stepping alone costs the numpy path about 300 numpy calls of fixed cost each; the
numba kernels of this package do the same step and observation in a few calls, with the same
results bit for bit (the numpy code stays the reference; see :mod:`sim.compiled.step_kernel`).

numba is optional (``pip install swarmsearch[fast]``): nothing outside this package imports
it, and :func:`load_numba` is the one place that tries. Backends:

- ``"numpy"``: the reference, any number of worlds;
- ``"compiled"``: the numba kernels (ImportError naming the extra without numba);
- ``"auto"`` (default): compiled when numba imports and ``n_envs <= AUTO_MAX_ENVS``, else numpy.

Kernels are cached on disk (``cache=True``): the first use on a machine compiles them
(measured by ``swarmsearch bench env``, key ``compile_s``), later processes load them.
"""

from __future__ import annotations

import importlib
import logging
from types import ModuleType

BACKENDS = ("auto", "numpy", "compiled")
#: Largest n_envs for which "auto" picks the compiled kernels: the largest batch measured, where
#: they were still 1.4x (paper) to 1.9x (large) faster than numpy; there was no crossover from
#: 1 world (15x, 11x) up to it (one core, README).
AUTO_MAX_ENVS = 4096
#: The install extra that brings numba.
EXTRA = "swarmsearch[fast]"

_log = logging.getLogger(__name__)


def load_numba() -> ModuleType | None:
    """numba if it imports, else None (the one import attempt; tests replace it)."""
    try:
        return importlib.import_module("numba")
    except ImportError as err:
        _log.debug("numba does not import (%s): the numpy backend only", err)
        return None


def resolve_backend(backend: str, n_envs: int) -> str:
    """The backend that runs: ``"numpy"`` or ``"compiled"`` for a requested ``backend``."""
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if backend == "numpy":
        return "numpy"
    if load_numba() is None:
        if backend == "compiled":
            raise ImportError(f"backend='compiled' needs numba, which does not import here: install the "
                              f"'fast' extra ({EXTRA}) or use backend='numpy'")
        return "numpy"
    if backend == "auto" and n_envs > AUTO_MAX_ENVS:
        return "numpy"
    _log.debug("compiled backend for %d worlds", n_envs)
    return "compiled"
