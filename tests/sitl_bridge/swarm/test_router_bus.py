"""``swarmsearch swarm --bus router`` (sitl_bridge/swarm/bus_topology.py): the launcher starts a
zenoh router and every process meets through it as a client; the mission flies as peer to
peer does, and the router is stopped with the rest."""

from __future__ import annotations

import os
import re

import pytest

from sitl_bridge.agent.eventlog import read_events
from sitl_bridge.swarm.bus_topology import check_topology
from sitl_bridge.swarm.launcher import SwarmConfig, run_swarm
from tests.harness.swarm_harness import agent_summary, run_paper_swarm


def test_an_unknown_topology_is_refused_by_name_before_anything_starts(tmp_path) -> None:
    with pytest.raises(ValueError, match="unknown bus topology 'mesh': choose one of peer, router"):
        check_topology("mesh")
    with pytest.raises(ValueError, match="unknown bus topology 'mesh'"):
        run_swarm(SwarmConfig(scenario="paper", bus="mesh", out_dir=tmp_path / "run"))
    assert not (tmp_path / "run" / "router.out").exists()


@pytest.mark.network
@pytest.mark.slow
@pytest.mark.timeout(400)
def test_a_swarm_through_a_local_router_finds_the_targets_and_stops_the_router(tmp_path) -> None:
    _, report = run_paper_swarm(tmp_path / "run", "--bus", "router")
    assert report["run"]["bus"] == "router" and report["agents_failed"] == [] and report["collisions"] == 0, report
    assert report["targets_found"] == report["targets_total"], report
    router_out = (tmp_path / "run" / "router.out").read_text()
    endpoint = re.search(r"listening on (tcp/127\.0\.0\.1:\d+)", router_out)
    assert endpoint and report["run"]["zenoh_hub"] == endpoint.group(1), router_out
    assert "router stopping" in router_out  # stopped in order, after the agents and the server
    assert not _alive(report["run"]["pids"]["router"])
    assert report["real_time"]["router_cpu_fraction"] is not None
    for uav in range(4):
        peers_seen = {r["peer"] for r in read_events(tmp_path / "run" / f"agent{uav}.jsonl")
                      if r["kind"] == "bus" and r.get("alive") is True}
        assert peers_seen == set(range(4)) - {uav}, (uav, peers_seen)  # every peer heard through the router
        assert agent_summary(tmp_path / "run", uav)["targets_found"] == report["targets_total"]


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True
