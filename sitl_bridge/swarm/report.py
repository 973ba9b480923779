"""The mission report of a swarm run, computed from the simulator's ground truth.

Sources (all written by the simulator side, none by the agents' beliefs):

- ``world.jsonl``: the ``swarmsearch.world/1`` stream (vehicles, obstacles, targets with
  ``found``) recorded from zenoh; positions local NED metres, stamps on the swarm clock;
- the server's ``--stats-json`` (collision count, real-time factor, rejected input);
- the vehicles' tlogs (STATUSTEXT: failsafes, fence breaches and crashes as they happened).

The agents' logs add only what is theirs to say: exit status, outcome, decision latency.

Definitions. ``targets_found``: targets whose ``found`` flag the last world message holds.
``time_to_find_all_s``: simulated seconds from the first world message (the simulator's
start, within 1/world_hz) to the first in which every target is found, None if never;
``search_time_to_find_all_s`` counts from the first agent decision instead.
``collisions``: the server's crash count (obstacle or vehicle collisions).
``min_separation_m``: the smallest distance between two airborne vehicles (more than
``AIRBORNE_M`` above home) over the recorded world messages. ``path_length_m[i]``: the sum of
the distances vehicle i moved between consecutive world messages. ``uav_failures``: the planned
vehicle failures (scenario ``[attrition]``) as the server recorded them when it failed each
vehicle (its ``--stats-json``: ``uav`` 0-based, ``time_s`` the server's simulated seconds since
its start, ``step`` the scenario step of the plan, ``pos_ned_m`` where it was), the simulator's
own record rather than the agents' word. ``success``: every target found (by the surviving UAVs
once some failed), no collision and every agent ended normally
(:attr:`AgentResult.ended_normally`), where an agent that left because its vehicle failed
(:attr:`AgentResult.left_on_vehicle_failure`) ends normally only if the server did fail that
vehicle; a planned failure is no failed mission.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sitl_bridge.agent.exit_codes import EXIT_VEHICLE_FAILED
from sitl_bridge.bus.messages import MessageError, WorldMessage, decode_world
from sitl_bridge.swarm.tlogs import TlogSummary

#: Metres above home beyond which a vehicle counts as airborne for the separation figure.
AIRBORNE_M = 1.0


@dataclass(frozen=True)
class AgentResult:
    """How agent ``uav``'s process ended and what its log's summary record said (or None)."""

    uav: int
    exit: str
    exit_code: int | None
    summary: dict[str, Any] | None
    stopped_by_launcher: bool = False

    @property
    def ended_normally(self) -> bool:
        """It wrote its summary and exited 0 (mission complete or interrupted) or 1 (its
        mission time limit); a kill, a crash or a refusal to start (exit 2) is abnormal."""
        return self.exit_code in (0, 1) and self.summary is not None

    @property
    def left_on_vehicle_failure(self) -> bool:
        """It wrote its summary and exited :data:`~sitl_bridge.agent.exit_codes.EXIT_VEHICLE_FAILED`:
        its vehicle reported MAV_STATE_EMERGENCY and it left the swarm."""
        return self.exit_code == EXIT_VEHICLE_FAILED and self.summary is not None

    def as_dict(self) -> dict[str, Any]:
        s = self.summary or {}
        return {"uav": self.uav, "exit": self.exit, "exit_code": self.exit_code,
                "stopped_by_launcher": self.stopped_by_launcher,
                "outcome": s.get("outcome", "no summary (process died)"), "steps": s.get("steps"),
                "targets_known": s.get("targets_found"), "latency_ms_p50": s.get("latency_ms_p50"),
                "latency_ms_p99": s.get("latency_ms_p99"), "safety_counts": s.get("safety_counts", {})}


def read_world_log(path: str | Path) -> tuple[list[WorldMessage], int]:
    """World messages of a recording and how many lines were refused (torn or invalid)."""
    messages, refused = [], 0
    p = Path(path)
    if not p.exists():
        return [], 0
    with open(p, encoding="utf-8") as handle:
        for line in handle:
            try:
                messages.append(decode_world(line.strip()))
            except MessageError:
                refused += 1
    return messages, refused


def world_arrays(messages: Sequence[WorldMessage], n_vehicles: int) -> tuple[np.ndarray, np.ndarray]:
    """(stamps (T,) s, vehicle positions (T, n_vehicles, 3) NED m; NaN where absent)."""
    stamps = np.array([m.stamp_s for m in messages], dtype=np.float64)
    pos = np.full((len(messages), n_vehicles, 3), np.nan)
    for t, msg in enumerate(messages):
        for v in msg.vehicles:
            if v.uav < n_vehicles:
                pos[t, v.uav] = v.pos_ned_m
    return stamps, pos


def path_lengths_m(pos: np.ndarray) -> list[float]:
    """Distance each vehicle moved: pos (T, N, 3) metres -> N floats (NaN steps skipped)."""
    if pos.shape[0] < 2:
        return [0.0] * pos.shape[1]
    steps = np.linalg.norm(np.diff(pos, axis=0), axis=2)
    return [float(x) for x in np.nansum(steps, axis=0)]


def min_separation_m(pos: np.ndarray) -> float | None:
    """Smallest distance between two airborne vehicles over time; None if never two aloft."""
    best = math.inf
    for frame in pos:
        aloft = frame[np.isfinite(frame).all(axis=1) & (-frame[:, 2] > AIRBORNE_M)]
        if len(aloft) < 2:
            continue
        d = np.linalg.norm(aloft[:, None, :] - aloft[None, :, :], axis=2)
        np.fill_diagonal(d, np.inf)
        best = min(best, float(d.min()))
    return None if math.isinf(best) else best


def _first_decision_stamp(agent_logs: Iterable[list[dict[str, Any]]]) -> float | None:
    stamps = [rec["t_s"] for records in agent_logs for rec in records if rec.get("kind") == "decision"]
    return min(stamps) if stamps else None


def _find_times(messages: Sequence[WorldMessage], first_decision_s: float | None) -> dict[str, Any]:
    t0 = messages[0].stamp_s if messages else None
    all_found_at = next((m.stamp_s for m in messages if m.targets and all(t.found for t in m.targets)), None)
    return {
        "time_to_find_all_s": None if all_found_at is None or t0 is None else all_found_at - t0,
        "search_time_to_find_all_s": (None if all_found_at is None or first_decision_s is None
                                      else max(0.0, all_found_at - first_decision_s)),
        "sim_duration_s": (messages[-1].stamp_s - t0) if t0 is not None else 0.0,
    }


def _events(tlogs: Sequence[TlogSummary], t0: float | None) -> tuple[list[dict], list[dict]]:
    def rel(t: float) -> float:
        return t - t0 if t0 is not None else t

    failsafes = [{"uav": s.sysid - 1, "t_s": rel(e.t_s), "text": e.text} for s in tlogs for e in s.failsafes()]
    crashes = [{"uav": s.sysid - 1, "t_s": rel(e.t_s), "text": e.text} for s in tlogs for e in s.crashes()]
    return sorted(failsafes, key=lambda e: e["t_s"]), sorted(crashes, key=lambda e: e["t_s"])


def uav_failures(stats: dict[str, Any] | None) -> list[dict[str, Any]]:
    """The server's record of the vehicles it failed (module docstring), by time; [] without one."""
    if stats is None:
        return []
    return sorted((dict(f) for f in stats.get("uav_failures", [])), key=lambda f: (f["time_s"], f["uav"]))


def latency_figures(agents: Sequence[AgentResult]) -> dict[str, float | None]:
    """Worst per-agent p50 and p99 decision latency (ms) over the agents that reported one."""
    p50 = [a.summary["latency_ms_p50"] for a in agents if a.summary and a.summary.get("steps")]
    p99 = [a.summary["latency_ms_p99"] for a in agents if a.summary and a.summary.get("steps")]
    return {"latency_ms_p50_max": max(p50) if p50 else None, "latency_ms_p99_max": max(p99) if p99 else None}


def build_report(*, scenario_name: str, n_vehicles: int, messages: Sequence[WorldMessage], world_refused: int,
                 stats: dict[str, Any] | None, tlogs: Sequence[TlogSummary], agents: Sequence[AgentResult],
                 agent_logs: Sequence[list[dict[str, Any]]], run: dict[str, Any]) -> dict[str, Any]:
    """The report (see the module docstring); JSON-ready."""
    last = messages[-1] if messages else None
    targets_total = len(last.targets) if last else None
    targets_found = sum(t.found for t in last.targets) if last else 0
    _, pos = world_arrays(messages, n_vehicles)
    failsafes, crashes = _events(tlogs, messages[0].stamp_s if messages else None)
    collisions = int(stats["crashes"]) if stats is not None else len(crashes)
    all_found = targets_total is not None and targets_found == targets_total
    failures = uav_failures(stats)
    failed_uavs = {f["uav"] for f in failures}
    ok = [a.ended_normally or (a.left_on_vehicle_failure and a.uav in failed_uavs) for a in agents]
    agents_ok = all(ok) and len(agents) == n_vehicles
    report: dict[str, Any] = {
        "schema": "swarmsearch.report/1",
        "scenario": scenario_name,
        "vehicles": n_vehicles,
        "success": bool(all_found and collisions == 0 and agents_ok),
        "mission_complete": bool(all_found and collisions == 0),
        "targets_found": targets_found,
        "targets_total": targets_total,
        **_find_times(messages, _first_decision_stamp(agent_logs)),
        "collisions": collisions,
        "collision_events": crashes,
        "min_separation_m": min_separation_m(pos),
        "path_length_m": path_lengths_m(pos),
        "failsafe_events": failsafes,
        "agents_failed": [a.uav for a, fine in zip(agents, ok, strict=True) if not fine],
        "uav_failures": failures,
        "agents": [a.as_dict() for a in agents],
        **latency_figures(agents),
        "world_messages": len(messages),
        "world_messages_refused": world_refused,
        "server": stats,
        "run": run,
    }
    return report


def write_report(path: str | Path, report: dict[str, Any]) -> None:
    Path(path).write_text(json.dumps(report, indent=2, allow_nan=False, default=str) + "\n", encoding="utf-8")
