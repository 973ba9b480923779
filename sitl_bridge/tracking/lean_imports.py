"""The tracker's imports of filterpy and scipy, without executing the packages they pull in at
import time that a flying agent never calls (each still loads, for real, on first use).

Every module of the tracker takes filterpy and scipy from here, so the deferral comes first. The
tracker calls two filterpy classes (:class:`~filterpy.kalman.KalmanFilter`,
:class:`~filterpy.kalman.IMMEstimator`), scipy.linalg's ``expm`` (:mod:`.models`), scipy.special's
``gammaincinv`` (:mod:`.association`) and scipy.optimize's ``linear_sum_assignment``. Imported
the plain way, they cost an agent process about 45 MB of resident memory more than the tracker
needs (73.6 MB against 28.8 MB; filterpy 2.0.0, scipy 1.17.1, numpy 2.4; the ``tracker`` stage of
``swarmsearch bench agent``'s ``memory_breakdown``), in four packages. Imported before the lean
tracker, each adds (RSS): filterpy.stats 46 MB (scipy.stats brings scipy.optimize, and scipy's
array-API shim numpy.testing and numpy.f2py, with it), scipy.optimize's package 24 MB,
numpy.testing and numpy.f2py 7 MB.

``filterpy.stats`` (and through it scipy.stats)
    ``filterpy/__init__.py`` line 30 imports it (``from . import stats``), like every other
    subpackage; ``filterpy/stats/stats.py`` line 31-33 import scipy.sparse, scipy.sparse.linalg and
    ``from scipy.stats import norm, multivariate_normal``, and line 41 calls
    ``multivariate_normal.logpdf`` once at import (a probe for scipy's ``allow_singular``). The
    Kalman modules take one name from it, ``from filterpy.stats import logpdf``
    (``kalman/kalman_filter.py`` line 129; ``EKF.py``, ``UKF.py`` and ``CubatureKalmanFilter.py``
    line 28, ``fading_memory.py`` line 29, ``information_filter.py`` line 26). ``kalman_filter.py``
    calls it in ``KalmanFilter.log_likelihood`` (line 1209, which ``likelihood`` reads, line 1222),
    ``log_likelihood_of`` (line 1260) and the functional ``update`` (line 1506); the tracker's
    filters (:class:`~sitl_bridge.tracking.filters.GaussianLikelihoodKF`) compute the
    log-likelihood themselves and the IMM reads ``likelihood`` through them
    (``kalman/IMM.py`` line 175), so it never runs in flight.
``scipy.optimize``
    ``scipy/optimize/__init__.py`` imports all of scipy.optimize (minimisers, linprog, root
    finders; with them scipy.sparse, scipy.spatial, scipy.fft, scipy.constants) to export
    ``linear_sum_assignment`` from its compiled submodule ``scipy.optimize._lsap``, the one
    function the tracker calls.
``numpy.testing`` (with unittest, difflib, pprint) and ``numpy.f2py`` (with charset_normalizer)
    scipy's array-API shim clones numpy's namespace at import
    (``scipy/_lib/array_api_compat/numpy/__init__.py`` line 9; ``clone_module`` in
    ``scipy/_lib/array_api_compat/_internal.py`` line 56-71 reads every public name of numpy), and
    numpy's module ``__getattr__`` imports these two on that read (``import numpy.testing as
    testing``). The shim only binds them; nothing reads an attribute of either.

How: each is registered in ``sys.modules`` (and on its parent package, as the import system does)
before anything imports it, as its real module object (its spec, ``__file__``, ``__path__``)
unexecuted, holding a module ``__getattr__`` (PEP 562). The first read of any name the module
does not hold yet executes the package in place, once, under a lock, and returns the name: the
same object then is the real module, so ``sys.modules`` never changes under anyone and anything
that does call these modules (a test, a later feature) works as before. A submodule import reads
only ``__path__``, so ``scipy.optimize._lsap`` loads without ``scipy/optimize/__init__.py``. For
``filterpy.stats``, whose ``logpdf`` the Kalman modules bind at import, the stand-in also holds a
``logpdf`` that executes the package and calls the real one (same arguments, same result).

Why not :class:`importlib.util.LazyLoader` (the standard library's tool): its module executes on any
attribute read, and ``from filterpy.stats import logpdf`` (and ``from scipy.stats import norm``, and
the submodule import's ``__path__``) read one at import time, so it would defer nothing here; and
CPython 3.11's LazyLoader has no lock (gh-114763) while the agent runs threads.

A package already imported when :func:`defer_unused_modules` runs is left alone (so a process that
loaded scipy.stats keeps it, and nothing changes for it); filterpy.stats is deferred only while
filterpy itself is not imported yet.
"""

from __future__ import annotations

import importlib.machinery
import importlib.util
import sys
import threading
from types import ModuleType
from typing import Any

#: package -> the names a stand-in forwards (the names other modules bind from it at import).
DEFERRED_PACKAGES: dict[str, tuple[str, ...]] = {
    "filterpy.stats": ("logpdf",),
    "scipy.optimize": (),
    "numpy.testing": (),
    "numpy.f2py": (),
}


class _DeferredPackage:
    """A package's module object registered unexecuted, holding a module ``__getattr__`` and
    forwarding functions for ``names``; the first use of any executes the package in place, once."""

    def __init__(self, spec: importlib.machinery.ModuleSpec, names: tuple[str, ...]) -> None:
        if spec.loader is None:
            raise ImportError(f"no loader for {spec.name}", name=spec.name)
        self.loader = spec.loader
        self.module = importlib.util.module_from_spec(spec)
        self.lock = threading.RLock()
        self.executed = False
        self.stand_ins: dict[str, Any] = {"__getattr__": self.attribute}
        self.stand_ins.update({name: self.forwarder(name) for name in names})
        self.module.__dict__.update(self.stand_ins)

    def load(self) -> ModuleType:
        with self.lock:
            if not self.executed:
                for name in self.stand_ins:
                    del self.module.__dict__[name]
                try:
                    self.loader.exec_module(self.module)
                except BaseException:
                    self.module.__dict__.update(self.stand_ins)  # the next use tries again
                    raise
                self.executed = True
        return self.module

    def attribute(self, name: str) -> Any:
        return getattr(self.load(), name)

    def forwarder(self, name: str) -> Any:
        def forward(*args: Any, **kwargs: Any) -> Any:
            return getattr(self.load(), name)(*args, **kwargs)

        forward.__name__ = forward.__qualname__ = name
        forward.__doc__ = f"{self.module.__name__}.{name}, loaded on first call ({__name__})."
        return forward


def _defer(name: str, forwarded: tuple[str, ...]) -> None:
    """Register package ``name`` unexecuted (module docstring). Its parent is either imported or
    a top-level package whose spec is found without importing it."""
    parent_name, _, child = name.rpartition(".")
    parent = sys.modules.get(parent_name)
    if parent is not None:
        locations = getattr(parent, "__path__", None)
    else:
        parent_spec = importlib.util.find_spec(parent_name)
        locations = parent_spec.submodule_search_locations if parent_spec is not None else None
    spec = importlib.machinery.PathFinder.find_spec(name, list(locations)) if locations else None
    if spec is None or spec.loader is None or spec.submodule_search_locations is None:
        return  # not an installed package here: nothing to defer
    module = _DeferredPackage(spec, forwarded).module
    sys.modules[name] = module
    if parent is not None:
        setattr(parent, child, module)


def defer_unused_modules() -> None:
    """Register the :data:`DEFERRED_PACKAGES` not imported yet (filterpy.stats only while
    filterpy is not imported either). Call before the tracker's libraries are imported; idempotent."""
    import numpy  # noqa: F401 (the parents of the deferred submodules; both are light)
    import scipy  # noqa: F401

    for name, forwarded in DEFERRED_PACKAGES.items():
        if name in sys.modules or (name == "filterpy.stats" and "filterpy" in sys.modules):
            continue
        _defer(name, forwarded)


def is_deferred(name: str) -> bool:
    """Whether package ``name`` is registered by this module and not executed yet."""
    attribute = sys.modules[name].__dict__.get("__getattr__") if name in sys.modules else None
    return isinstance(getattr(attribute, "__self__", None), _DeferredPackage)


defer_unused_modules()

# The imports themselves, after the deferral (its point).
from filterpy.kalman import IMMEstimator, KalmanFilter  # noqa: E402
from scipy.linalg import expm  # noqa: E402
from scipy.special import gammaincinv  # noqa: E402

try:  # the compiled submodule scipy.optimize exports it from (scipy/optimize/__init__.py)
    from scipy.optimize._lsap import linear_sum_assignment
except ImportError:  # pragma: no cover (a scipy that moved it: the public name, at full cost)
    from scipy.optimize import linear_sum_assignment

__all__ = ["IMMEstimator", "KalmanFilter", "defer_unused_modules", "expm", "gammaincinv", "is_deferred",
           "linear_sum_assignment"]
