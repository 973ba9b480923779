"""Checks a swarm run makes before it starts anything, each failing with one clear error.

- the team size fits the scenario's starts (:func:`check_team_size`);
- this process may open enough files for the run (:func:`check_open_files`): the launcher
  holds, per child, its output file and the zenoh hub's TCP link to it, and the server holds
  a UDP socket and a tlog per vehicle; a soft limit below the estimate is raised to the hard
  limit when that suffices, else the run is refused naming ``ulimit -n``;
- free ports are found by :func:`sitl_bridge.swarm.ports.free_udp_block` (an ``OSError``
  naming the range when none is left), before any child starts.
"""

from __future__ import annotations

import logging

log = logging.getLogger(__name__)

#: Descriptors a swarm run's busiest process needs per UAV, and on top (interpreter, zenoh, logs).
FDS_PER_UAV, FDS_BASE = 6, 64


class PreflightError(ValueError):
    """The run cannot start as asked; the message says why and what to change."""


def check_team_size(requested: int, starts: int, scenario_name: str, flag: str = "--vehicles") -> None:
    """Refuse a team size the scenario has no starts for (or below 1)."""
    if not 1 <= requested <= starts:
        from sim.scenario import team_layout_name

        laid_out = f"{scenario_name}-{requested}uav"
        hint = f", or the scenario laid out for the team: --scenario {laid_out}" \
            if requested > starts and team_layout_name(laid_out) is not None else ""
        raise PreflightError(f"{flag} {requested}: scenario '{scenario_name}' has {starts} UAV starts "
                             f"(use 1..{starts}, or a scenario with more starts, e.g. swarm32{hint})")


def open_files_needed(n_uav: int) -> int:
    """The estimate of file descriptors for ``n_uav`` UAVs (see the module docstring)."""
    return FDS_BASE + FDS_PER_UAV * n_uav


def check_open_files(n_uav: int) -> None:
    """Make sure this process (and the children, which inherit the limit) may open enough
    files for ``n_uav`` UAVs; raises :class:`PreflightError` naming ``ulimit -n`` if not."""
    import resource

    need = open_files_needed(n_uav)
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    if soft == resource.RLIM_INFINITY or soft >= need:
        return
    if hard == resource.RLIM_INFINITY or hard >= need:
        resource.setrlimit(resource.RLIMIT_NOFILE, (need, hard))
        log.info("raised the open-files limit from %d to %d for %d UAVs", soft, need, n_uav)
        return
    raise PreflightError(f"{n_uav} UAVs need about {need} open files, and this shell allows {soft} "
                         f"(hard limit {hard}): raise it (ulimit -n {need}) or fly fewer UAVs")
