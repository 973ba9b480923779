"""Live progress of a swarm run on stderr: targets found, each UAV's status and position,
elapsed time.

On a terminal a few lines are redrawn in place (ANSI cursor-up and erase-line); elsewhere
(a pipe, a log file, CI) one plain line is written every ``log_interval_s``. Status is the
UAV's own word from its team message (``starting``, ``searching``, ``done``, ...) or
``(silent)`` before the first one; positions are the simulator's truth, east/north/up metres.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO

from sitl_bridge.swarm.watch import SwarmSnapshot


def status_lines(snapshot: SwarmSnapshot, n_vehicles: int, elapsed_wall_s: float,
                 running_agents: int) -> list[str]:
    """The progress text: a headline, then one line per UAV."""
    world = snapshot.world
    if world is None:
        found, total = "?", "?"
    else:
        found, total = str(sum(t.found for t in world.targets)), str(len(world.targets))
    head = (f"[{elapsed_wall_s:6.1f}s] targets found {found}/{total}  agents running {running_agents}/{n_vehicles}"
            f"  world msgs {snapshot.worlds_seen}")
    lines = [head]
    positions = {v.uav: v.pos_ned_m for v in world.vehicles} if world is not None else {}
    for i in range(n_vehicles):
        team = snapshot.team.get(i)
        status = team.status if team is not None else "(silent)"
        pos = positions.get(i)
        where = f"E{pos[1]:7.1f} N{pos[0]:7.1f} U{-pos[2]:6.1f} m" if pos is not None else "position unknown"
        known = f"knows {len(team.targets_found)} targets" if team is not None else ""
        lines.append(f"  uav {i:2d} {status:<10s} {where}  {known}")
    return lines


def one_line(snapshot: SwarmSnapshot, n_vehicles: int, elapsed_wall_s: float, running_agents: int) -> str:
    """A single-line form for logs: headline plus status counts."""
    lines = status_lines(snapshot, n_vehicles, elapsed_wall_s, running_agents)
    counts: dict[str, int] = {}
    for i in range(n_vehicles):
        team = snapshot.team.get(i)
        key = team.status if team is not None else "silent"
        counts[key] = counts.get(key, 0) + 1
    return lines[0] + "  status " + ", ".join(f"{k} {v}" for k, v in sorted(counts.items()))


class ProgressDisplay:
    """Writes progress to ``stream`` (default stderr) as described in the module docstring."""

    def __init__(self, n_vehicles: int, stream: TextIO | None = None, tty: bool | None = None,
                 refresh_s: float = 0.5, log_interval_s: float = 5.0, max_lines: int = 20) -> None:
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty() if tty is None else tty
        self.n_vehicles = n_vehicles
        self.interval_s = refresh_s if self.tty else log_interval_s
        self.max_lines = max_lines
        self._next_s = 0.0
        self._drawn = 0

    def update(self, snapshot: SwarmSnapshot, elapsed_wall_s: float, running_agents: int,
               force: bool = False) -> None:
        now = time.monotonic()
        if not force and now < self._next_s:
            return
        self._next_s = now + self.interval_s
        if not self.tty:
            self.stream.write(one_line(snapshot, self.n_vehicles, elapsed_wall_s, running_agents) + "\n")
            self.stream.flush()
            return
        lines = status_lines(snapshot, self.n_vehicles, elapsed_wall_s, running_agents)
        if len(lines) > self.max_lines:
            lines = [*lines[:self.max_lines - 1], f"  ... {len(lines) - self.max_lines + 1} more UAVs"]
        erase = "\x1b[F\x1b[2K" * self._drawn
        self.stream.write(erase + "\n".join(lines) + "\n")
        self.stream.flush()
        self._drawn = len(lines)

    def finish(self) -> None:
        """Leave the last drawn frame on screen."""
        self._drawn = 0
