"""kill -9 of an agent mid-mission (issue 6, "Faults" and "Nothing lost").

A paper swarm flies (real server, four agents over MAVSDK, zenoh). Agent 1 is SIGKILLed while
searching. Server side (the vehicle's tlog, simulated seconds): the vehicle switches to Hold (the
offboard-loss failsafe, COM_OF_LOSS_T = 1 s; its STATUSTEXT marks the switch) within 1.5 s of
the last setpoint it got, and its HEARTBEAT reports HOLD. The
others (their JSON-lines logs, and a liveliness subscriber on the hub, wall seconds) see the
token gone within about 1 s (lease 1 s) and keep sending setpoints. The agent is started again
with the same arguments: it neither arms nor takes off (no ARM or TAKEOFF command reaches the
vehicle after the kill; its summary says ``took_off: false``), re-enters OFFBOARD and the team
completes the mission (every target found in world truth, every UAV's knowledge right). The
killed agent's log parses to its last line (at most that one torn). No process is left.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

import pytest

from tests.harness.fault_checks import (
    all_targets_found,
    assert_no_orphans,
    assert_team_knowledge_right,
    decisions,
    log_parses_to_the_end,
    processes_of,
    summary,
)
from tests.harness.fault_swarm import FaultSwarm, FaultSwarmConfig
from tests.harness.swarm_harness import paper_policy
from tests.harness.tlog_observer import TlogTail
from tests.harness.waiting import wait_until

pytestmark = [pytest.mark.network, pytest.mark.slow, pytest.mark.timeout(480)]
log = logging.getLogger(__name__)
SPEED = 2.0
VICTIM = 1
ARM, TAKEOFF = 400, 22


def _mode_after(tail: TlogTail, start: int, mode: str) -> object:
    tail.poll()
    return next((e for e in tail.events[start:] if e.kind == "mode" and e.value[0] == mode), None)


def test_killed_agent_vehicle_holds_peers_notice_and_restart_rejoins(tmp_path: Path) -> None:
    policy = paper_policy(tmp_path.parent)
    swarm = FaultSwarm(FaultSwarmConfig(out_dir=tmp_path / "run", policy=policy, speed=SPEED))
    seen = []
    try:
        swarm.open()
        swarm.start_all()
        tail = TlogTail(swarm.tlog_path(0, VICTIM), VICTIM + 1)
        wait_until(lambda: len(decisions(swarm.agent_records(VICTIM, 0))) >= 3, 150, "the victim's first decisions")
        wait_until(lambda: _mode_after(tail, 0, "OFFBOARD"), 30, "the victim's vehicle in OFFBOARD")
        seen = processes_of(swarm)
        kill_unix = time.time()
        kill_wall = swarm.kill(swarm.agent(VICTIM, 0))
        tail.poll()
        at_kill = len(tail.events)
        last_setpoint_s = tail.last_client_frame_s()
        hold = wait_until(lambda: _mode_after(tail, at_kill, "HOLD"), 30, "Hold after the kill")
        gone_wall = wait_until(lambda: swarm.liveliness.first(VICTIM, False, kill_wall), 30, "the token gone")
        swarm.start_agent(VICTIM)  # the very same arguments
        seen += processes_of(swarm)
        wait_until(lambda: all(c.poll() is not None for c in swarm.all_agents()), 300, "every agent to finish")
        tail.poll()
        failsafe = next(e for e in tail.events[at_kill:] if e.kind == "text" and e.value.startswith("Failsafe: offb"))
        results = {
            "hold_switch_after_last_setpoint_sim_s": failsafe.t_s - last_setpoint_s,
            "hold_heartbeat_after_last_setpoint_sim_s": hold.t_s - last_setpoint_s,
            "hold_seen_after_kill_wall_s": hold.seen_s - kill_wall,
            "token_gone_at_hub_wall_s": gone_wall - kill_wall,
        }
        kill_swarm_s = swarm.swarm_time(kill_unix)
        for uav in range(swarm.n):
            if uav == VICTIM:
                continue
            records = swarm.agent_records(uav, 0)
            gone = next(r for r in records if r["kind"] == "bus" and r["peer"] == VICTIM and r["alive"] is False)
            results[f"uav{uav}_saw_it_gone_sim_s"] = gone["t_s"] - kill_swarm_s
            after = [d for d in decisions(records) if kill_swarm_s < d["t_s"] < gone["t_s"] + 2.0 * SPEED]
            assert after and all(d["sent"] for d in after), f"uav {uav} stopped commanding after the kill"
            assert summary(records)["outcome"] == "complete", summary(records)
            assert swarm.agent(uav).poll() == 0
        log.warning("kill -9 figures: %s", results)
        print("kill -9 figures:", results)  # noqa: T201
        # the vehicle switches to Hold (its failsafe STATUSTEXT) within 1.5 simulated seconds of
        # its last setpoint; its HEARTBEAT says so at the latest one heartbeat period (1 s) later
        # (the server's immediate mode announcement misses failsafe switches: see the report)
        assert results["hold_switch_after_last_setpoint_sim_s"] <= 1.5
        assert results["hold_heartbeat_after_last_setpoint_sim_s"] <= 1.5 + 1.0
        # the peers: the token is gone within the 1 s lease (plus zenoh's and the log's tick)
        assert results["token_gone_at_hub_wall_s"] <= 1.5
        for uav in (0, 2, 3):
            assert results[f"uav{uav}_saw_it_gone_sim_s"] <= 1.5 * SPEED
        # the restarted agent: no arming, no take-off, back in OFFBOARD, mission complete
        after_kill = tail.events[at_kill:]
        commands = [e.value for e in after_kill if e.kind == "command"]
        assert ARM not in commands and TAKEOFF not in commands, commands
        assert any(e.kind == "setpoint" for e in after_kill)
        assert any(e.kind == "mode" and e.value == ("OFFBOARD", True) for e in after_kill)
        restarted = summary(swarm.agent_records(VICTIM, 1))
        assert restarted is not None and restarted["took_off"] is False, restarted
        assert restarted["outcome"] == "complete" and swarm.agent(VICTIM, 1).poll() == 0
        first_summary = summary(swarm.agent_records(0, 0))
        assert first_summary["took_off"] is True  # the positive control
        assert all_targets_found(swarm)
        assert_team_knowledge_right(swarm)
        # nothing lost: the killed agent's log parses to the end
        complete, torn = log_parses_to_the_end(swarm.agent_log(VICTIM, 0))
        assert complete >= 3 and summary(swarm.agent_records(VICTIM, 0)) is None
        print(f"killed agent log: {complete} records, last torn: {torn}")  # noqa: T201
    finally:
        swarm.close()
    assert_no_orphans(swarm, seen)
