"""A multi-host swarm through ``swarmsearch router``: three network namespaces on this machine
stand for three hosts. The "hub" runs the zenoh router, the autopilot server and a world
recorder; agents 0 and 1 run on host "a", agents 2 and 3 on host "b". Each host reaches the
hub over its own veth pair in a private /30 that exists only inside these namespaces
(a: 10.200.0.1 <-> 10.200.0.2, b: 10.200.0.5 <-> 10.200.0.6); a and b cannot reach each
other, so everything the agents share goes through the router. MAVLink: each agent sends
first (``udpout://`` to its vehicle's port on the hub), as a vehicle on a radio would be
reached. zenoh: the shipped ``agent-via-router.json5`` (client mode, no multicast).

Needs root and ``ip netns``; without them the test is skipped with the reason.
"""

from __future__ import annotations

import json
import signal
import subprocess
import time
import uuid
from pathlib import Path

import pytest

from sitl_bridge.swarm.report import read_world_log
from tests.harness.netns import ip, netns_unavailable
from tests.harness.swarm_harness import REPO, kill_tree, paper_policy, start, swarm_cli
from tests.harness.waiting import wait_until

pytestmark = [pytest.mark.network, pytest.mark.slow, pytest.mark.timeout(300)]
CLIENT_CONFIG = str(REPO / "sitl_bridge" / "configs" / "agent-via-router.json5")
HUB_ADDR = {"a": "10.200.0.1", "b": "10.200.0.5"}
HOST_ADDR = {"a": "10.200.0.2", "b": "10.200.0.6"}
HOST_OF_UAV = {0: "a", 1: "a", 2: "b", 3: "b"}
BIND_BASE, BASE = 24580, 24540  # fixed ports are fine: they exist only inside the namespaces


@pytest.fixture
def namespaces():  # type: ignore[no-untyped-def]
    reason = netns_unavailable()
    if reason is not None:
        pytest.skip(reason)
    tag = uuid.uuid4().hex[:6]
    names = {role: f"ss{tag}-{role}" for role in ("hub", "a", "b")}
    made: list[str] = []
    try:
        for name in names.values():
            ip("netns", "add", name)
            made.append(name)
            ip("-n", name, "link", "set", "lo", "up")
        for host in ("a", "b"):
            hub_if, host_if = f"to-{host}", "to-hub"
            ip("-n", names["hub"], "link", "add", hub_if, "type", "veth", "peer", "name", host_if,
                "netns", names[host])
            ip("-n", names["hub"], "addr", "add", f"{HUB_ADDR[host]}/30", "dev", hub_if)
            ip("-n", names[host], "addr", "add", f"{HOST_ADDR[host]}/30", "dev", host_if)
            ip("-n", names["hub"], "link", "set", hub_if, "up")
            ip("-n", names[host], "link", "set", host_if, "up")
        yield names
    finally:
        for name in made:
            subprocess.run(["ip", "netns", "del", name], check=False, capture_output=True, timeout=20)


def _in(ns: str, argv: list[str]) -> list[str]:
    return ["ip", "netns", "exec", ns, *argv]


def _every_target_found(world_log: Path) -> bool:
    """The last world message recorded so far has every target found."""
    world, _ = read_world_log(world_log)
    return bool(world) and all(t.found for t in world[-1].targets)


def test_agents_on_two_hosts_share_knowledge_through_the_router(namespaces: dict, tmp_path: Path) -> None:
    policy = paper_policy(tmp_path.parent)
    swarm_id, epoch, speed = f"netns-{uuid.uuid4().hex[:8]}", repr(time.time()), "4"
    hub_zenoh = "tcp/127.0.0.1:7447"
    procs: list[subprocess.Popen] = []
    try:
        router = start(_in(namespaces["hub"], swarm_cli("router", "--listen", "tcp/0.0.0.0:7447")),
                       tmp_path / "router.out")
        procs.append(router)
        wait_until(lambda: "listening" in (tmp_path / "router.out").read_text(), 30, "the router")
        procs.append(start(_in(namespaces["hub"], swarm_cli(
            "view", "--swarm-id", swarm_id, "--zenoh-config", CLIENT_CONFIG, "--zenoh-connect", hub_zenoh,
            "--record", str(tmp_path / "world.jsonl"), "--quiet")), tmp_path / "view.out"))
        server = start(_in(namespaces["hub"], swarm_cli(
            "sitl", "--scenario", "paper", "--speed", speed, "--clock-epoch", epoch, "--swarm-id", swarm_id,
            "--bind-base-port", str(BIND_BASE), "--base-port", str(BASE), "--gcs-bind-base-port", "0",
            "--tlog-dir", str(tmp_path / "tlogs"), "--stats-json", str(tmp_path / "stats.json"), "--world-hz", "10",
            "--zenoh-config", CLIENT_CONFIG, "--zenoh-connect", hub_zenoh)), tmp_path / "sitl.out")
        procs.append(server)
        agents = {}
        for uav, host in HOST_OF_UAV.items():
            agents[uav] = start(_in(namespaces[host], swarm_cli(
                "agent", "--uav", str(uav), "--scenario", "paper", "--policy", policy,
                "--connect", f"udpout://{HUB_ADDR[host]}:{BIND_BASE + uav}", "--speed", speed,
                "--clock-epoch", epoch, "--swarm-id", swarm_id, "--zenoh-config", CLIENT_CONFIG,
                "--zenoh-connect", f"tcp/{HUB_ADDR[host]}:7447", "--log", str(tmp_path / f"agent{uav}.jsonl"),
                "--arm")),  # the vehicle is on another "host": arming it needs the confirmation
                tmp_path / f"agent{uav}.out")
            procs.append(agents[uav])
        codes = {uav: p.wait(150) for uav, p in agents.items()}
        wait_until(lambda: _every_target_found(tmp_path / "world.jsonl"), 15.0,
                   "the recorder on the hub to log a world message with every target found")
        for proc in (procs[1], server, router):
            proc.send_signal(signal.SIGINT)
            proc.wait(30)
    finally:
        for proc in procs:
            if proc.poll() is None:
                kill_tree(proc)
    assert codes == {0: 0, 1: 0, 2: 0, 3: 0}, [(tmp_path / f"agent{u}.out").read_text()[-800:] for u in codes]
    logs = {uav: [json.loads(x) for x in (tmp_path / f"agent{uav}.jsonl").read_text().splitlines()] for uav in codes}
    for uav, records in logs.items():
        summary = records[-1]
        assert summary["kind"] == "summary" and summary["mission_complete"] is True, summary
        assert summary["targets_found"] == 3
        other_host = {u for u, h in HOST_OF_UAV.items() if h != HOST_OF_UAV[uav]}
        heard_alive = {r["peer"] for r in records if r["kind"] == "bus" and r["alive"]}
        assert other_host <= heard_alive, (uav, heard_alive)  # liveliness crossed the router
        assert summary["bus"]["accepted"]["team"] > 10  # team messages crossed it too
        assert max(r["peers"] for r in records if r["kind"] == "decision") == 3
    # the simulator's truth, recorded on the hub: every target found, nobody crashed
    world, refused = read_world_log(tmp_path / "world.jsonl")
    assert refused == 0 and len(world) > 50
    assert all(t.found for t in world[-1].targets) and len(world[-1].targets) == 3
    assert json.loads((tmp_path / "stats.json").read_text())["crashes"] == 0
    # UAV 3 (host b) flies the east lane and is the only one whose radar reaches the east
    # target; agents 0 and 1 on host a know all three, so that knowledge came through the router
    east = max(world[-1].targets, key=lambda t: t.pos_ned_m[1])
    tracks = {v.uav: [] for v in world[0].vehicles}
    for msg in world:
        for v in msg.vehicles:
            tracks[v.uav].append(v.pos_ned_m)
    for uav in (0, 1):
        closest = min(((p[0] - east.pos_ned_m[0]) ** 2 + (p[1] - east.pos_ned_m[1]) ** 2) ** 0.5
                      for p in tracks[uav])
        assert closest > 30.0  # radar range is 20 m: host a's UAVs never saw the east target themselves
