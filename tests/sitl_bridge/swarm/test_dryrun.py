"""``swarmsearch agent --dry-run`` never arms, takes off or sends setpoints, checked on the
server side: the vehicle's tlog holds every frame the agent sent, and none of them is an
arming / take-off / mode / land command or a SET_POSITION_TARGET_*. The e2e test's tlogs are
the positive control (a flying agent's ARM_DISARM and setpoints are found there)."""

from __future__ import annotations

import json
import signal
from pathlib import Path

import pytest

from sitl_bridge.swarm.tlogs import read_tlog
from tests.harness.ports import free_udp_block
from tests.harness.swarm_harness import (
    REPO,
    decisions_logged,
    kill_tree,
    paper_policy,
    start,
    swarm_cli,
)
from tests.harness.waiting import wait_until

pytestmark = [pytest.mark.network, pytest.mark.timeout(180)]


HIL_AGENT = str(REPO / "launch_scripts" / "hil_agent.sh")


@pytest.mark.parametrize(("launcher", "backend"), [("cli", "mavsdk"), ("cli", "pymavlink"), ("hil_agent.sh", "mavsdk")])
def test_dry_run_sends_no_arming_and_no_setpoints(tmp_path: Path, launcher: str, backend: str) -> None:
    """The CLI with --dry-run, and hil_agent.sh without --arm (its safe default)."""
    policy = paper_policy(tmp_path.parent)
    port = free_udp_block(1, "127.0.0.1")
    server = start(swarm_cli("sitl", "--scenario", "paper", "--vehicles", "1", "--speed", "4", "--base-port",
                             str(port), "--bind-base-port", "0", "--gcs-bind-base-port", "0", "--tlog-dir",
                             str(tmp_path), "--stats-json", str(tmp_path / "stats.json")), tmp_path / "sitl.out")
    log = tmp_path / "agent0.jsonl"
    options = ["--uav", "0", "--scenario", "paper", "--policy", policy, "--backend", backend,
               "--connect", f"udpin://127.0.0.1:{port}", "--speed", "4", "--no-multicast",
               "--zenoh-listen", "tcp/127.0.0.1:0", "--log", str(log),
               "--max-mission-s", "3600"]  # the test stops it: the scenario's 75 s are 19 s of wall at speed 4
    argv = swarm_cli("agent", "--dry-run", *options) if launcher == "cli" else ["bash", HIL_AGENT, *options]
    agent = start(argv, tmp_path / "agent.out")
    try:
        wait_until(lambda: decisions_logged(log) >= 10, 90, "ten dry-run decisions")
        agent.send_signal(signal.SIGINT)
        assert agent.wait(30) == 0
        server.send_signal(signal.SIGINT)
        assert server.wait(30) == 0
    finally:
        for proc in (agent, server):
            if proc.poll() is None:
                kill_tree(proc)
    records = [json.loads(line) for line in log.read_text().splitlines()]
    decisions = [r for r in records if r["kind"] == "decision"]
    assert len(decisions) >= 10 and not any(d["sent"] for d in decisions)
    assert records[-1]["kind"] == "summary" and records[-1]["took_off"] is False
    tlog = read_tlog(tmp_path / "vehicle1.tlog", 1)
    assert tlog.frames > 100
    assert tlog.frames_received >= 1  # the agent did talk to the vehicle (heartbeats, requests)
    assert tlog.moving_commands() == 0, tlog.commands_received
    assert tlog.setpoints_received == {}
    assert not any(t.text == "Armed" or t.text.startswith("Takeoff") for t in tlog.texts)
    assert json.loads((tmp_path / "stats.json").read_text())["crashes"] == 0
