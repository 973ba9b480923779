"""Optional compiled (numba) backend of :class:`sim.env.SearchEnv`, and the choice of backend.

One env stepping alone costs the numpy path about 300 numpy calls of fixed cost each; the
numba kernels of this package do the same step and observation in a few calls, with the same
results bit for bit (the numpy code stays the reference; see :mod:`sim.compiled.step_kernel`).

numba is optional (``pip install swarmsearch[fast]``): nothing outside this package imports
it, and :func:`load_numba` is the one place that tries. Backends:

- ``"numpy"``: the reference, any number of worlds;
- ``"compiled"``: the numba kernels (ImportError naming the extra without numba);
- ``"auto"`` (default): compiled when numba imports and ``n_envs <= AUTO_MAX_ENVS``, else numpy
  (numpy too, with a warning, if the observation layout changed and the kernels were not updated:
  they write :data:`COMPILED_LAYOUT`).

Kernels are cached on disk (``cache=True``): the first use on a machine compiles them
(measured by ``swarmsearch bench env``, key ``compile_s``), later processes load them.
"""

from __future__ import annotations

import importlib
import logging
from types import ModuleType

from sim.observation import K_OBSTACLES, M_PEERS, ObservationLayout
from sim.visits import N_BLOCKS

BACKENDS = ("auto", "numpy", "compiled")
#: Largest n_envs for which "auto" picks the compiled kernels: the largest batch measured, where
#: they were still 1.4x (paper) to 1.9x (large) faster than numpy; there was no crossover from
#: 1 world (15x, 11x) up to it (one core, README).
AUTO_MAX_ENVS = 4096
#: The install extra that brings numba.
EXTRA = "swarmsearch[fast]"
#: The observation layout the kernels write (sim/compiled/observe_kernel.py): version, part sizes.
COMPILED_LAYOUT = (3, {"own_pos": 3, "own_vel": 3, "obstacles": 8 * K_OBSTACLES, "found_fraction": 1,
                       "time_fraction": 1, "visit_patch": 27, "unvisited_dir": 6, "coverage_blocks": N_BLOCKS,
                       "peers": 8 * M_PEERS})

_log = logging.getLogger(__name__)


def load_numba() -> ModuleType | None:
    """numba if it imports, else None (the one import attempt; tests replace it)."""
    try:
        return importlib.import_module("numba")
    except ImportError as err:
        _log.debug("numba does not import (%s): the numpy backend only", err)
        return None


def layout_supported(layout: ObservationLayout) -> bool:
    """Whether the kernels write ``layout`` (:data:`COMPILED_LAYOUT`)."""
    version, sizes = COMPILED_LAYOUT
    return layout.version == version and dict(zip(layout.names, layout.sizes, strict=True)) == sizes


def resolve_backend(backend: str, n_envs: int, layout: ObservationLayout | None = None) -> str:
    """The backend that runs, ``"numpy"`` or ``"compiled"``, for a requested ``backend``;
    ``layout`` (when given) must be one the kernels write for ``"compiled"``, and ``"auto"``
    falls back to numpy with a warning when it is not."""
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
    if layout is not None and not layout_supported(layout):
        message = (f"the compiled kernels write observation layout {COMPILED_LAYOUT}, this build has version "
                   f"{layout.version} {dict(zip(layout.names, layout.sizes, strict=True))}: update "
                   "sim/compiled/observe_kernel.py")
        if backend == "compiled":
            raise NotImplementedError(message + " or use backend='numpy'")
        _log.warning("%s; backend 'auto' runs numpy meanwhile", message)
        return "numpy"
    return "compiled"
