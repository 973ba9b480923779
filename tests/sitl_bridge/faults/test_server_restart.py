"""The autopilot server restarts mid-mission (issue 6, "Faults").

A paper swarm flies; the ``swarmsearch sitl`` process is SIGKILLed and started again with the
same arguments and ports. Every agent logs the lost link within 3 s (wall; MAVLink's rule: no
HEARTBEAT for 3 s) and sends nothing while it is lost (no decision records). The restarted
server's vehicles are fresh: on the ground and disarmed. Once the link has been back for
``relink_settle_wall_s``, each agent arms and takes off again exactly as at start (the new
server's tlogs hold its ARM and TAKEOFF commands; the summary counts one relaunch), re-enters
OFFBOARD and the team completes the mission: every target found (in world truth, over both
server runs) and every UAV's team knowledge names the true targets. The killed server's tlogs
parse to the end (at most the last record torn). No process is left.
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from sitl_bridge.swarm.report import read_world_log
from sitl_bridge.swarm.tlogs import iter_frames, read_tlog
from tests.harness.fault_checks import (
    assert_no_orphans,
    assert_team_knowledge_right,
    decisions,
    processes_of,
    summary,
    targets_ever_found,
)
from tests.harness.fault_swarm import FaultSwarm, FaultSwarmConfig
from tests.harness.swarm_harness import paper_policy
from tests.harness.tlog_observer import TlogTail
from tests.harness.waiting import wait_until

pytestmark = [pytest.mark.network, pytest.mark.slow, pytest.mark.timeout(480)]
SPEED = 2.0
ARM, TAKEOFF = 400, 22
LOST, BACK = "link lost: not commanding", "link back: re-entering offboard"


def _link_events(records: list[dict], event: str) -> list[dict]:
    return [r for r in records if r.get("kind") == "link" and r.get("event") == event]


def test_server_restart_agents_stop_then_relaunch_and_complete(tmp_path: Path) -> None:
    policy = paper_policy(tmp_path.parent)
    swarm = FaultSwarm(FaultSwarmConfig(out_dir=tmp_path / "run", policy=policy, speed=SPEED))
    seen = []
    try:
        swarm.open()
        swarm.start_all()
        for uav in range(swarm.n):
            wait_until(lambda u=uav: len(decisions(swarm.agent_records(u, 0))) >= 3, 150, f"uav {uav} deciding")
        seen = processes_of(swarm)
        kill_wall = swarm.kill(swarm.starts.server[0])
        detected: dict[int, float] = {}

        def all_detected() -> bool:
            now = time.monotonic()
            for uav in range(swarm.n):
                if uav not in detected and _link_events(swarm.agent_records(uav, 0), LOST):
                    detected[uav] = now - kill_wall
            return len(detected) == swarm.n

        wait_until(all_detected, 30, "every agent to log the lost link", interval_s=0.05)
        down_for_s = 2.0  # the server stays down a moment after the last agent noticed
        time.sleep(down_for_s)
        swarm.start_server()
        seen += processes_of(swarm)
        wait_until(lambda: all(c.poll() is not None for c in swarm.all_agents()), 300, "every agent to finish")
        print("link loss detected after the kill (wall s):", {u: round(t, 3) for u, t in detected.items()})  # noqa: T201
        for uav in range(swarm.n):
            assert detected[uav] <= 3.0, detected  # the link monitor: 3 s without HEARTBEAT
            records = swarm.agent_records(uav, 0)
            lost, back = _link_events(records, LOST)[0], _link_events(records, BACK)[0]
            # nothing commanded while the link was lost
            assert not [d for d in decisions(records) if lost["t_s"] <= d["t_s"] <= back["t_s"]]
            relaunch = [r for r in records if r.get("kind") == "link" and "took off again" in r.get("event", "")]
            assert relaunch and lost["t_s"] < relaunch[0]["t_s"] <= back["t_s"]
            assert any(d["sent"] for d in decisions(records) if d["t_s"] > back["t_s"])
            end = summary(records)
            assert end["outcome"] == "complete" and end["link_losses"] == 1 and end["relaunches"] == 1, end
            assert swarm.agent(uav).poll() == 0
            # server side: the restarted vehicle was armed and took off again, by this agent
            tail = TlogTail(swarm.tlog_path(1, uav), uav + 1)
            tail.poll()
            commands = [e.value for e in tail.events if e.kind == "command"]
            assert ARM in commands and TAKEOFF in commands, commands
            assert any(e.kind == "mode" and e.value == ("OFFBOARD", True) for e in tail.events)
            assert any(e.kind == "setpoint" for e in tail.events)
        for uav in range(swarm.n):  # nothing lost: the killed server's tlogs parse to the end
            data = swarm.tlog_path(0, uav).read_bytes()
            parsed = sum(8 + len(frame) for *_, frame in iter_frames(data))
            assert len(data) - parsed < 8 + 280, (uav, len(data), parsed)  # at most one torn record
            assert read_tlog(swarm.tlog_path(0, uav), uav + 1).commands_received.get(ARM) >= 1
        messages, refused = read_world_log(swarm.out / "world.jsonl")
        assert refused == 0 and len({m.stamp_s for m in messages}) > 100
        assert targets_ever_found(swarm) == set(range(len(swarm.scenario.targets)))
        assert_team_knowledge_right(swarm)
    finally:
        swarm.close()
    assert_no_orphans(swarm, seen)
