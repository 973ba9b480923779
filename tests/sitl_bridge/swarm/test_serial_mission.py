"""A whole search mission over a 57600-baud serial line, as with a telemetry radio: the real
``swarmsearch sitl --serial-pty --serial-baud 57600`` and the real ``swarmsearch agent`` (pymavlink
backend, ``--connect serial:///dev/pts/N:57600``) on a one-UAV scenario, meeting over zenoh on
loopback. The agent arms, takes off, searches and ends with the mission complete."""

from __future__ import annotations

import re
import signal
import subprocess
import time
from pathlib import Path

import pytest

from sim.scenario import load_scenario, scenario_text
from sitl_bridge.swarm.ports import free_tcp_port, free_udp_block
from tests.harness.swarm_harness import REPO, kill_tree, start, swarm_cli
from tests.harness.waiting import wait_until

pytestmark = [pytest.mark.network, pytest.mark.slow, pytest.mark.timeout(420)]
BAUD = 57600


def _one_uav_scenario(path: Path) -> Path:
    """The paper scenario with one UAV, no obstacles and one target 3 units north of its start."""
    text, _ = scenario_text("paper")
    text = re.sub(r"starts = \[\[.*?\]\]\s*(#.*)?\n", "starts = [[1.0, 1.0, 2.0]]\n", text, count=1)
    text = re.sub(r'name = "paper"', 'name = "serial-one"', text, count=1)
    head = text.split("[[obstacles]]")[0]
    path.write_text(head + "\n[[targets]]\nposition = [1.0, 4.0, 1.5]\n")
    scenario = load_scenario(str(path))
    assert (scenario.n_uav, scenario.n_targets, len(scenario.obstacles)) == (1, 1, 0)
    return path


def test_an_agent_completes_its_search_over_a_57600_serial_line(tmp_path: Path) -> None:
    scenario = _one_uav_scenario(tmp_path / "serial-one.toml")
    hub = f"tcp/127.0.0.1:{free_tcp_port()}"
    port = free_udp_block(1, "127.0.0.1")
    # the radar's topics (the server publishes none without a swarm id) and one clock, as the launcher gives them
    swarm = ["--swarm-id", f"serial{port}", "--clock-epoch", repr(time.time())]
    server = start(swarm_cli("sitl", "--scenario", str(scenario), *swarm, "--speed", "1", "--base-port", str(port),
                             "--bind-base-port", "0", "--gcs-bind-base-port", "0", "--serial-pty",
                             "--serial-baud", str(BAUD), "--stats-json", str(tmp_path / "stats.json"),
                             "--no-multicast-scouting", "--zenoh-listen", hub), tmp_path / "sitl.out")
    try:
        out = tmp_path / "sitl.out"
        line = wait_until(lambda: re.search(r"serial port (/dev/pts/\d+) at (\d+) baud", out.read_text()), 90.0,
                          "the server's serial port line")
        device, baud = line.group(1), int(line.group(2))
        assert baud == BAUD
        agent = subprocess.run(
            swarm_cli("agent", "--uav", "0", "--scenario", str(scenario), *swarm, "--policy", "lawnmower",
                      "--backend", "pymavlink", "--connect", f"serial://{device}:{BAUD}", "--arm",
                      "--speed", "1", "--max-mission-s", "150", "--log", str(tmp_path / "agent0.jsonl"),
                      "--no-multicast-scouting", "--zenoh-connect", hub),
            cwd=REPO, check=False, capture_output=True, text=True, timeout=360)
        server.send_signal(signal.SIGINT)
        server.wait(30)
    finally:
        if server.poll() is None:
            kill_tree(server)
    assert agent.returncode == 0, agent.stderr[-3000:]
    assert re.search(r"uav 0: complete; \d+ steps, 1/1 targets known", agent.stderr), agent.stderr[-2000:]
