"""The ``--ray`` options of ``swarmsearch train`` and ``swarmsearch eval``, and the connection to Ray.

:func:`add_ray_arguments` adds, with one spelling for both commands:

- ``--ray [ADDRESS]``: run the workers as Ray actors; no ADDRESS (or ``local``) starts a Ray
  instance on this machine with every core (``num_cpus = os.cpu_count()``, no dashboard, quiet
  logs) and stops it at the end; ``HOST:PORT`` joins the cluster whose head ``ray start --head``
  started there; ``auto`` joins the cluster this machine's ``ray start`` joined (or
  ``RAY_ADDRESS``). A cluster that was joined is left running.
- ``--ray-workers N``: how many workers (one CPU each; default: every CPU of the cluster).

:func:`ray_cluster` connects and checks, before any work starts; each failure is one
``ValueError`` line (``swarmsearch`` prints it and exits 2):

- Ray is not importable: the extra to install;
- a local instance that does not start (Ray gives its raylet 30 s; a heavily loaded machine);
- nothing answers at ``HOST:PORT`` (a TCP connection within :data:`CONNECT_TIMEOUT_S`; Ray itself
  would wait minutes);
- Ray cannot join what answers there;
- ``--ray-workers`` is above the cluster's CPUs.

Tests and scripts that have called ``ray.init`` themselves keep their Ray: :func:`ray_cluster`
then neither starts nor stops one.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import socket
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

log = logging.getLogger(__name__)

#: ``--ray`` without an address (kept equal to policy.train.config.RAY_LOCAL; this module stays torch-free)
RAY_LOCAL = "local"
#: seconds the reachability check waits for a TCP connection to a cluster's head
CONNECT_TIMEOUT_S = 5.0
#: what to install for --ray
INSTALL_HINT = "pip install 'swarmsearch[ray]' (or: pip install 'ray>=2.9')"


def add_ray_arguments(parser: argparse.ArgumentParser, *, what: str, suppress_defaults: bool = False) -> None:
    """Add ``--ray`` and ``--ray-workers`` (module docstring) in a group of their own. ``what``
    says what the workers do, for the help. ``suppress_defaults`` leaves options not given out of
    the namespace (``swarmsearch train``'s convention); otherwise they default to None."""
    group = parser.add_argument_group("Ray (several cores or machines)")
    default = argparse.SUPPRESS if suppress_defaults else None
    group.add_argument("--ray", nargs="?", const=RAY_LOCAL, default=default, metavar="ADDRESS",
                       help=f"{what} as Ray actors: alone (or 'local') on a Ray instance started on this "
                       "machine, 'HOST:PORT' on the cluster whose head is there (ray start --head), "
                       "'auto' on the cluster this machine joined")
    group.add_argument("--ray-workers", type=int, default=default, metavar="N",
                       help="Ray workers, one CPU each (default: every CPU of the cluster)")


@dataclass(frozen=True)
class RayCluster:
    """The Ray this process is connected to: the address asked for and the cluster's CPUs."""

    address: str
    cpus: int
    started_here: bool


def _import_ray() -> Any:
    """The ``ray`` module, or a ValueError that says what to install."""
    try:
        import ray
    except ImportError as exc:
        raise ValueError(f"--ray needs Ray, which is not installed here ({exc}): {INSTALL_HINT}") from None
    return ray


def host_and_port(address: str) -> tuple[str, int] | None:
    """(host, port) of ``HOST:PORT`` or ``ray://HOST:PORT``; None for ``auto``. ValueError for another shape."""
    if address == "auto":
        return None
    bare = address.removeprefix("ray://")
    host, sep, port = bare.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"--ray {address}: not a cluster address (HOST:PORT, ray://HOST:PORT, auto, or "
                         "nothing for a local instance)")
    return host.strip("[]"), int(port)


def check_reachable(address: str, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
    """ValueError unless something accepts a TCP connection at ``address`` within ``timeout_s``."""
    target = host_and_port(address)
    if target is None:
        return
    try:
        with socket.create_connection(target, timeout=timeout_s):
            pass
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        if isinstance(exc, TimeoutError):
            reason = f"no answer within {timeout_s:g} s"
        raise ValueError(f"--ray {address}: no Ray cluster answers there ({reason}); start its head with "
                         "`ray start --head --port PORT` on that machine, or check the address") from None


def check_workers(workers: int | None, cpus: int, address: str) -> None:
    """ValueError when ``workers`` (one CPU each) does not fit the cluster's ``cpus``."""
    if workers is None:
        return
    if workers < 1:
        raise ValueError(f"--ray-workers must be >= 1, got {workers}")
    if workers > cpus:
        raise ValueError(f"--ray-workers {workers} is more than the {cpus} CPUs of the Ray cluster ({address}); "
                         f"use at most {cpus}, or add machines (ray start --address HEAD:PORT)")


@contextlib.contextmanager
def ray_cluster(address: str, workers: int | None = None) -> Iterator[RayCluster]:
    """Connect to Ray as ``--ray ADDRESS`` asks (module docstring), check ``workers`` against its
    CPUs, and disconnect at the end (stopping a local instance this started)."""
    if workers is not None and workers < 1:
        raise ValueError(f"--ray-workers must be >= 1, got {workers}")
    ray = _import_ray()
    started_here = False
    if not ray.is_initialized():
        if address != RAY_LOCAL:
            check_reachable(address)
        kwargs: dict = {"include_dashboard": False, "logging_level": logging.WARNING, "log_to_driver": False}
        try:
            if address == RAY_LOCAL:
                ray.init(address="local", num_cpus=os.cpu_count(), **kwargs)
            else:
                ray.init(address=address, **kwargs)
        except Exception as exc:  # ray.init raises bare Exception too (a raylet that did not start in its 30 s)
            what = "could not start a local Ray instance" if address == RAY_LOCAL else "could not join the Ray cluster"
            raise ValueError(f"--ray {address}: {what}: {exc}") from None
        started_here = True
    else:
        log.info("using the Ray this process is already connected to")
    try:
        cpus = int(ray.cluster_resources().get("CPU", 0))
        check_workers(workers, cpus, address)
        log.info("Ray cluster %s: %d CPUs", address, cpus)
        yield RayCluster(address=address, cpus=cpus, started_here=started_here)
    finally:
        if started_here:
            ray.shutdown()
