"""A stalled agent (SIGSTOP for 2 s, then SIGCONT) does not delay the others' decisions (issue 15).

A paper swarm flies (real server, four agents over MAVSDK, zenoh through the hub, speed 2).
Agent 1's process group is stopped for 2 wall seconds mid-search: it neither reads nor
answers anything, so its zenoh session's queues toward it fill and its lease runs out. The
others keep deciding at their step rate through the stall (no gap between two of their
decisions longer than 1.5 steps of wall time plus 0.25 s of scheduling on this shared machine)
and their decision latency in the stall stays within the larger of 50 ms and twice their own
p99 of the run. The stalled agent decides again after SIGCONT. Figures are printed.
"""

from __future__ import annotations

import logging
import signal
import time
from pathlib import Path

import numpy as np
import pytest

from tests.harness.fault_checks import decisions, summary
from tests.harness.fault_swarm import FaultSwarm, FaultSwarmConfig
from tests.harness.swarm_harness import paper_policy
from tests.harness.waiting import wait_until

pytestmark = [pytest.mark.network, pytest.mark.slow, pytest.mark.timeout(400)]
log = logging.getLogger(__name__)
SPEED = 2.0
VICTIM = 1
STALL_WALL_S = 2.0
STEP_S = 0.5  # the paper scenario's decision step, swarm seconds


def test_a_stopped_agent_does_not_delay_the_others(tmp_path: Path) -> None:
    policy = paper_policy(tmp_path.parent)
    swarm = FaultSwarm(FaultSwarmConfig(out_dir=tmp_path / "run", policy=policy, speed=SPEED, max_mission_s=80.0))
    try:
        swarm.open()
        swarm.start_all()
        wait_until(lambda: all(len(decisions(swarm.agent_records(u, 0))) >= 4 for u in range(swarm.n)), 150,
                   "every agent's first decisions")
        stop_unix = time.time()
        swarm.agent(VICTIM).signal_group(signal.SIGSTOP)
        time.sleep(STALL_WALL_S)  # the fault itself lasts this long; nothing is counted across it
        swarm.agent(VICTIM).signal_group(signal.SIGCONT)
        cont_unix = time.time()
        t_stop, t_cont = swarm.swarm_time(stop_unix), swarm.swarm_time(cont_unix)
        wait_until(lambda: any(d["t_s"] > t_cont for d in decisions(swarm.agent_records(VICTIM, 0))), 30,
                   "the stopped agent to decide again")
        wait_until(lambda: all(c.poll() is not None for c in swarm.all_agents()), 200, "every agent to finish")
    finally:
        swarm.close()
    figures = {}
    for uav in range(swarm.n):
        if uav == VICTIM:
            continue
        records = decisions(swarm.agent_records(uav, 0))
        times = np.array([d["t_s"] for d in records])
        window = [d for d in records if t_stop - STEP_S <= d["t_s"] <= t_cont + STEP_S]
        in_stall = np.array([d["t_s"] for d in window])
        gaps_wall_s = np.diff(in_stall) / SPEED
        p99_run = float(np.percentile([d["latency_ms"] for d in records], 99))
        worst_in_stall = max(d["latency_ms"] for d in window)
        figures[uav] = {"decisions_in_stall": len(window), "max_gap_wall_s": float(gaps_wall_s.max()),
                        "latency_ms_max_in_stall": worst_in_stall, "latency_ms_p99_run": p99_run}
        assert len(times) > 0 and len(window) >= int(STALL_WALL_S * SPEED / STEP_S), figures[uav]
        assert gaps_wall_s.max() <= 1.5 * STEP_S / SPEED + 0.25, figures[uav]
        assert worst_in_stall <= max(50.0, 2.0 * p99_run), figures[uav]
        assert summary(swarm.agent_records(uav, 0)) is not None
    print("slow-subscriber figures:", figures)  # noqa: T201
    log.warning("slow-subscriber figures: %s", figures)
