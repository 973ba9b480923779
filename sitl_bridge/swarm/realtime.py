"""Whether a swarm run held real time, and its worst figures (issue 15).

A run holds real time when every agent that decided kept its decision latency p99 within
``decision_p99_ms`` (20 ms, the bound issue 15 sets: 4 % of the shipped 0.5 s decision step,
within one 50 ms setpoint period) and every vehicle received its setpoints at
``setpoint_fraction`` (95 %) of the links' nominal stream rate
(:data:`sitl_bridge.links.base.SETPOINT_RATE_HZ`, 20 Hz; both links re-send the last
setpoint at that rate), and the server's clock kept up with the wall clock (its real-time
factor, simulated over wall seconds, at least ``server_rtf_min``, 0.95: a server that falls
behind stretches every swarm second, and rates counted on its clock look faster than they
are). :func:`real_time_figures` computes the verdict and the worst
figures from the agents' summary records, the vehicles' tlogs and the launcher's process
samples (:mod:`sitl_bridge.swarm.proc_sampler`), so a degraded run says so in its report.

Which decisions count. Given the agents' event logs, the decision latencies are those of the
*swarm window* (:func:`swarm_window_s`): from the latest first decision of any agent to the
earliest last decision of an agent that ended its mission in order (:data:`ENDED_IN_ORDER`:
its time limit, the mission done, a stop; not its vehicle failed, its link lost or its process
killed, after which the others search on, so their decisions then count), the span in which
the whole swarm flies. On one machine the agents that end first tear their processes down (interpreter
exit, the MAVSDK and zenoh sessions closed, the summary written: a burst of CPU) while the
others still decide, and their liveliness tokens leave, so the others hand their lanes over:
measured, 2026-12-18, ``bench swarm --uavs 4,8,16``, the last decision of the agents was the
slowest of the run, 60-450 ms against a window p99 of 9-29 ms. Those decisions exist only
where many agents share one machine's cores and end together; the whole run's figures stay in
the report beside the window's (``decision_ms_p99_worst_whole_run``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sitl_bridge.links.base import SETPOINT_RATE_HZ
from sitl_bridge.swarm.tlogs import iter_frames

#: Agent outcomes (``AgentSummary.outcome``) that end a mission in order: the swarm window
#: closes at the first of them (module docstring).
ENDED_IN_ORDER = ("time limit", "complete", "interrupted")
#: SET_POSITION_TARGET_LOCAL_NED, the setpoint both links stream.
SETPOINT_MSGID = 84


@dataclass(frozen=True)
class RealTimeBounds:
    """decision_p99_ms: worst allowed per-agent p99 (ms); setpoint_fraction: least allowed
    setpoint rate at a vehicle as a fraction of ``nominal_setpoint_hz``."""

    decision_p99_ms: float = 20.0
    setpoint_fraction: float = 0.95
    nominal_setpoint_hz: float = SETPOINT_RATE_HZ
    server_rtf_min: float = 0.95


def setpoint_rate_hz(tlog_path: Path, sysid: int) -> float | None:
    """Setpoints per second vehicle ``sysid`` received (first to last; swarm seconds), or None
    with fewer than two."""
    times = np.array([t for t, src, msgid, _ in iter_frames(Path(tlog_path).read_bytes())
                      if msgid == SETPOINT_MSGID and src != sysid])
    if times.size < 2 or times[-1] <= times[0]:
        return None
    return float((times.size - 1) / (times[-1] - times[0]))


def _decisions(records: Sequence[dict[str, Any]]) -> list[tuple[float, float]]:
    """(swarm seconds, latency ms) of every decision event of one agent's log."""
    return [(float(r["t_s"]), float(r["latency_ms"])) for r in records
            if r.get("kind") == "decision" and "t_s" in r and "latency_ms" in r]


def swarm_window_s(agent_logs: Sequence[Sequence[dict[str, Any]]],
                   summaries: Sequence[dict[str, Any] | None]) -> tuple[float, float] | None:
    """(start, end) swarm seconds in which every agent that decided was deciding: from the
    latest first decision to the earliest last decision of an agent that ended in order (its
    summary's outcome, ``summaries`` in the order of ``agent_logs``, None for an agent that left
    none; module docstring; the latest last decision when none did); None when no agent decided
    or the spans do not overlap."""
    decisions = [(_decisions(records), None if summary is None else summary.get("outcome"))
                 for records, summary in zip(agent_logs, summaries, strict=True)]
    decided = [(d, outcome) for d, outcome in decisions if d]
    if not decided:
        return None
    start = max(d[0][0] for d, _ in decided)
    ends = [d[-1][0] for d, outcome in decided if outcome in ENDED_IN_ORDER]
    end = min(ends) if ends else max(d[-1][0] for d, _ in decided)
    return (start, end) if end > start else None


def window_latency_percentiles_ms(records: Sequence[dict[str, Any]], window_s: tuple[float, float]
                                  ) -> tuple[float, float] | None:
    """(p50, p99) ms of one agent's decisions inside ``window_s`` (inclusive), None if none."""
    lat = [ms for t, ms in _decisions(records) if window_s[0] <= t <= window_s[1]]
    return None if not lat else (float(np.percentile(lat, 50)), float(np.percentile(lat, 99)))


def _worst(values: Sequence[float | None], pick: Any = max) -> float | None:
    present = [v for v in values if v is not None]
    return pick(present) if present else None


def real_time_figures(summaries: Sequence[dict[str, Any] | None], setpoint_rates_hz: Sequence[float | None],
                      processes: dict[str, dict[str, Any]], speed: float = 1.0,
                      bounds: RealTimeBounds = RealTimeBounds(),
                      server_stats: dict[str, Any] | None = None,
                      agent_logs: Sequence[Sequence[dict[str, Any]]] | None = None) -> dict[str, Any]:
    """``holds_real_time`` and the worst figures: per-agent decision p50/p99 (ms; with
    ``agent_logs``, the agents' event records in the order of ``summaries``, those of the swarm
    window, module docstring; the whole run's p99 beside them), setpoint rate
    (Hz, wall: the tlog's swarm seconds times ``speed``), agent CPU fraction and RSS (from the
    agents' own summaries, else the process samples), the server's CPU fraction, and the bus's
    team-message latency p50/p99 (ms, wall) and largest gap between two messages of a peer.
    ``server_stats``: the server's ``--stats-json`` (real-time factor; None: not checked)."""
    decided = [s for s in summaries if s and s.get("steps")]
    rates = [None if r is None else r * speed for r in setpoint_rates_hz]  # per swarm second -> per wall second
    agent_proc = [v for k, v in processes.items() if k.startswith("agent")]
    cpu = [s.get("search_cpu_fraction") for s in decided] or [p.get("cpu_fraction") for p in agent_proc]
    bus = [s.get("bus_timing") or {} for s in decided]
    whole_p50 = _worst([s.get("latency_ms_p50") for s in decided])
    whole_p99 = _worst([s.get("latency_ms_p99") for s in decided])
    window = None if agent_logs is None else swarm_window_s(agent_logs, summaries)
    if window is None:
        p50, p99 = whole_p50, whole_p99
    else:
        percentiles = [window_latency_percentiles_ms(records, window) for records in agent_logs or ()]
        p50 = _worst([None if q is None else q[0] for q in percentiles])
        p99 = _worst([None if q is None else q[1] for q in percentiles])
    slowest_rate = _worst(rates, min)
    rtf = None if server_stats is None else server_stats.get("real_time_factor")
    all_rates = all(r is not None for r in rates)
    holds = (bool(summaries) and len(decided) == len(summaries) and p99 is not None
             and p99 <= bounds.decision_p99_ms and all_rates and slowest_rate is not None
             and slowest_rate >= bounds.setpoint_fraction * bounds.nominal_setpoint_hz
             and (rtf is None or rtf >= bounds.server_rtf_min))
    wall = 1.0 / speed
    return {
        "holds_real_time": bool(holds),
        "bounds": {"decision_p99_ms": bounds.decision_p99_ms,
                   "setpoint_hz_min": bounds.setpoint_fraction * bounds.nominal_setpoint_hz,
                   "server_real_time_factor_min": bounds.server_rtf_min},
        "server_real_time_factor": rtf,
        "server_lag_resets": None if server_stats is None else server_stats.get("lag_resets"),
        "agents_deciding": len(decided),
        "decision_window_s": None if window is None else window[1] - window[0],
        "decision_ms_p50_worst": p50,
        "decision_ms_p99_worst": p99,
        "decision_ms_p99_worst_whole_run": whole_p99,
        # the decision thread's own CPU per decision (whole run; the rest of a decision's latency is waiting)
        "decision_cpu_ms_p99_worst": _worst([s.get("decision_cpu_ms_p99") for s in decided]),
        "setpoint_hz_slowest": slowest_rate,
        "agent_cpu_fraction_max": _worst(cpu),
        "agent_cpu_fraction_mean": float(np.mean([c for c in cpu if c is not None])) if any(
            c is not None for c in cpu) else None,
        "agent_rss_mb_max": _worst([s.get("rss_peak_mb") for s in decided] or
                                   [p.get("rss_mb_max") for p in agent_proc]),
        "server_cpu_fraction": (processes.get("server") or {}).get("cpu_fraction"),
        "server_rss_mb_max": (processes.get("server") or {}).get("rss_mb_max"),
        # the zenoh router's share (--bus router; None: peer to peer)
        "router_cpu_fraction": (processes.get("router") or {}).get("cpu_fraction"),
        "bus_latency_ms_p50_worst": _scaled(_worst([b.get("latency_ms_p50") for b in bus]), wall),
        "bus_latency_ms_p99_worst": _scaled(_worst([b.get("latency_ms_p99") for b in bus]), wall),
        "bus_max_gap_ms": _scaled(_worst([b.get("max_gap_ms") for b in bus]), wall),
        "bus_team_late": int(sum(b.get("team_late", 0) for b in bus)),
        "bus_team_received": int(sum(b.get("team_received", 0) for b in bus)),
    }


def _scaled(value: float | None, factor: float) -> float | None:
    return None if value is None else value * factor
