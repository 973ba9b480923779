"""Soak: a long swarm run, the bus's latency over time, its largest gap, dropped and late
messages (issue 15, "The bus over time").

8 agents of ``swarm32`` (its first 8 starts) with the lawnmower through the decision path,
speed 2, each searching 1800 swarm seconds (30 simulated minutes, 15 wall minutes plus
start-up; at speed 4 the 2-core VM's server fell to a real-time factor of 0.86-0.93 on
2026-12-18, 8 agents at 14 % of a core each and the server at 50-56 %): telemetry (MAVLink),
radar, world truth and team messages flow the whole time. From every agent's summary record:
team-message latency percentiles per 60-swarm-second window, the largest gap between two team
messages of one searching peer, late messages (older than 0.5 swarm s on arrival) and the bus's
drops by reason. Asserted: no collision, no drop for overflow, decode or schema reasons, no
late message, every window's p99 under 1 swarm second, and no stall: no gap between two
messages of a searching peer above 4 decision steps. The figures are printed first (the
soak's report).

Why the 8 fly ``swarm32``'s 32-strip plan (each sweeps its own strip back and forth, a quarter
of the space, meeting the same obstacles again and again): the search must not end before the
30 minutes. Laid out for 8 (``swarm32-8uav``) they found all 24 targets in 1072 swarm seconds
(2026-12-18) and left.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sitl_bridge.agent.eventlog import read_events
from sitl_bridge.swarm.launcher import SwarmConfig, run_swarm

pytestmark = [pytest.mark.network, pytest.mark.slow, pytest.mark.heavy, pytest.mark.timeout(1500)]
SOAK_SWARM_S, SPEED, UAVS, STEP_S = 1800.0, 2.0, 8, 0.5


def test_soak_bus_latency_gaps_and_drops_over_30_simulated_minutes(tmp_path: Path) -> None:
    report = run_swarm(SwarmConfig(scenario="swarm32", vehicles=UAVS, policy="lawnmower", speed=SPEED,
                                   out_dir=tmp_path, plots=False, progress_tty=False,
                                   timeout_s=SOAK_SWARM_S / SPEED + 300.0,
                                   agent_extra_args=("--max-mission-s", f"{SOAK_SWARM_S:g}")))
    figures: dict = {"real_time": report["real_time"], "collisions": report["collisions"], "agents": {}}
    summaries = {}
    for uav in range(UAVS):
        s = next(r for r in reversed(read_events(tmp_path / f"agent{uav}.jsonl")) if r["kind"] == "summary")
        summaries[uav] = s
        timing = s["bus_timing"]
        figures["agents"][uav] = {"latency_ms_p50": timing["latency_ms_p50"],
                                  "latency_ms_p99": timing["latency_ms_p99"],
                                  "max_gap_ms": timing["max_gap_ms"], "late": timing["team_late"],
                                  "received": timing["team_received"], "dropped": s["bus"]["dropped"],
                                  "windows_p99_ms": [round(w["latency_ms_p99"], 1) for w in timing["windows"]]}
    print("soak figures:", json.dumps(figures, default=str))  # noqa: T201  (the report, before any verdict)
    assert report["collisions"] == 0 and report["agents_failed"] == [], report["uav_failures"]
    for s in summaries.values():
        timing, dropped = s["bus_timing"], s["bus"]["dropped"]
        assert s["search_wall_s"] * SPEED >= 0.9 * SOAK_SWARM_S, s["outcome"]
        assert all(dropped[reason] == 0 for reason in ("overflow", "decode", "schema")), dropped
        assert timing["team_late"] == 0, timing
        assert all(w["latency_ms_p99"] < 1000.0 for w in timing["windows"]), timing["windows"]
        assert timing["max_gap_ms"] <= 4 * STEP_S * 1e3, timing
