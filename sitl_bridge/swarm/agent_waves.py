"""Start a swarm's agents in waves, so that a large team's start-up does not starve the server.

An agent's start costs about 1.5 CPU seconds (its interpreter's imports, the MAVSDK server it
spawns, its zenoh session) before it waits for its vehicle's first HEARTBEAT. Started together,
64 agents are 100 CPU seconds on 2 cores: the simulated vehicles' server ran at a real-time
factor of 0.01-0.05 for that time and 38 agents gave up waiting for their first HEARTBEAT
(README, issue 15). In waves, each wave's agents are up (their event log says ``link
connected``, or they exited) before the next wave starts, so the burst is one wave's.

Default (:func:`wave_size`): every agent at once up to :data:`WAVES_ABOVE_UAVS` UAVs (a small
team's start stays as it was), else waves of :data:`DEFAULT_WAVE_UAVS`. ``swarmsearch swarm
--agent-wave N`` and ``swarmsearch bench swarm --agent-wave N`` choose (0: all at once).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from sitl_bridge.agent.eventlog import read_events
from sitl_bridge.swarm.processes import Child

log = logging.getLogger(__name__)

#: Teams up to this many UAVs start all at once by default.
WAVES_ABOVE_UAVS = 16
#: The default wave above that.
DEFAULT_WAVE_UAVS = 8
#: Wall seconds a wave may take to connect before the next starts anyway (a warning says so).
WAVE_TIMEOUT_S = 90.0
_POLL_S = 0.2


def wave_size(requested: int | None, n_uavs: int) -> int:
    """Agents per wave: ``requested`` (0: all ``n_uavs`` at once; None: the default above)."""
    if requested is None:
        return n_uavs if n_uavs <= WAVES_ABOVE_UAVS else DEFAULT_WAVE_UAVS
    if isinstance(requested, bool) or not isinstance(requested, int) or requested < 0:
        raise ValueError(f"--agent-wave must be an integer >= 0 (0: all at once), got {requested!r}")
    return n_uavs if requested == 0 else min(requested, n_uavs)


def has_connected(log_path: Path) -> bool:
    """Whether the agent logging to ``log_path`` reported its link up (``link`` ``connected``)."""
    if not log_path.exists():
        return False
    return any(r.get("kind") == "link" and r.get("event") == "connected" for r in read_events(log_path))


def start_in_waves(n_uavs: int, wave: int, start_agent: Callable[[int], Child], log_path: Callable[[int], Path],
                   keep_waiting: Callable[[], bool], timeout_s: float = WAVE_TIMEOUT_S) -> list[Child]:
    """Start agents 0..n_uavs-1 (``start_agent(i)``), ``wave`` at a time: the next wave once every
    agent of this one has connected (:func:`has_connected` on ``log_path(i)``) or exited, after
    ``timeout_s`` wall seconds in any case, or at once when ``keep_waiting()`` turns False (the
    server died, Ctrl-C: the caller's supervision then ends the run)."""
    agents: list[Child] = []
    for first in range(0, n_uavs, wave):
        batch = [start_agent(i) for i in range(first, min(n_uavs, first + wave))]
        agents += batch
        if first + wave < n_uavs:
            _wait_up(batch, range(first, first + len(batch)), log_path, keep_waiting, timeout_s)
    return agents


def _wait_up(batch: Sequence[Child], uavs: range, log_path: Callable[[int], Path], keep_waiting: Callable[[], bool],
             timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    pending = dict(zip(uavs, batch, strict=True))
    while pending and keep_waiting():
        for uav in [u for u, child in pending.items() if child.poll() is not None or has_connected(log_path(u))]:
            del pending[uav]
        if not pending:
            return
        if time.monotonic() > deadline:
            log.warning("agents %s did not connect within %.0f s; starting the next wave anyway",
                        sorted(pending), timeout_s)
            return
        time.sleep(_POLL_S)
