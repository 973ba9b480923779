"""A policy with an advisor (policy.advice) flown by ``swarmsearch swarm`` (real server, agents,
MAVLink, zenoh): each agent runs its own lawnmower beside the policy and feeds it its action."""

from __future__ import annotations

import pytest

from sitl_bridge.agent.eventlog import read_events
from tests.harness.swarm_harness import agent_summary, run_paper_swarm

pytestmark = [pytest.mark.network, pytest.mark.timeout(400)]


def test_an_advised_policy_flies_the_paper_mission_with_its_advisor_beside_it(tmp_path) -> None:
    """A policy whose observation ends with the lawnmower's action (here one that copies it:
    tests/policy/advised_artifacts.py) flies the mission through the agents' own lawnmowers.
    The agents start in waves of two (``--agent-wave 2``, sitl_bridge/swarm/agent_waves.py):
    agents 2 and 3 log nothing before agents 0 and 1 have connected."""
    from sim.scenario import load_scenario
    from tests.policy.advised_artifacts import save_copying_policy

    path = save_copying_policy(tmp_path / "copy.npz", load_scenario("paper"))
    rc, report = run_paper_swarm(tmp_path / "run", "--policy", str(path), "--agent-wave", "2")
    assert report["agents_failed"] == [] and report["collisions"] == 0, report
    assert sum(report["path_length_m"]) > 10.0, "the UAVs flew the advised setpoints"
    if report.get("holds_real_time"):
        assert rc == 0 and report["success"], report
    for uav in range(4):
        assert agent_summary(tmp_path / "run", uav)["policy_refusals"] == 0
        start = next(r for r in read_events(tmp_path / "run" / f"agent{uav}.jsonl") if r["kind"] == "policy")
        assert start["source"] == "npz" and start["advisor"] == "lawnmower"
    logs = [read_events(tmp_path / "run" / f"agent{uav}.jsonl") for uav in range(4)]
    connected = [next(r["t_s"] for r in records if r["kind"] == "link" and r["event"] == "connected")
                 for records in logs[:2]]
    second_wave_first_s = min(records[0]["t_s"] for records in logs[2:])
    assert second_wave_first_s >= max(connected), "the second wave started before the first had connected"
