"""Every script in ``examples/`` runs as its own process and does what its docstring says:
the offboard flight reaches altitude and flies north against a ``swarmsearch sitl`` this test
starts on free ports; the radar driver's scans reach an agent's bus, validated; the evaluation
prints a success rate for the episodes asked."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest

from sitl_bridge.bus.config import zenoh_config
from sitl_bridge.bus.session import SwarmBus
from tests.harness.ports import free_tcp_port, free_udp_port
from tests.harness.waiting import wait_until

REPO = Path(__file__).resolve().parents[2]
EXAMPLES = REPO / "examples"
pytestmark = pytest.mark.timeout(240)


def _example(name: str, *args: str, timeout_s: float = 120.0) -> list[str]:
    """Run ``examples/NAME`` to its end; its stdout lines (the test fails on a non-zero exit)."""
    done = subprocess.run([sys.executable, str(EXAMPLES / name), *args], cwd=REPO, capture_output=True, text=True,
                          timeout=timeout_s, check=False)
    assert done.returncode == 0, f"{name} exited {done.returncode}:\n{done.stderr[-3000:]}"
    return done.stdout.splitlines()


def test_every_example_is_short_documented_and_tested() -> None:
    scripts = sorted(p.name for p in EXAMPLES.glob("*.py"))
    # a new one gets a test here
    assert scripts == ["evaluate_policy.py", "fly_offboard.py", "publish_radar.py", "train_sb3_onnx.py"]
    for name in scripts:
        text = (EXAMPLES / name).read_text(encoding="utf-8")
        assert text.startswith('"""') and "python examples/" + name in text, f"{name}: docstring with its command"
        assert len(text.splitlines()) <= 40, f"{name} is longer than an example should be"


@pytest.fixture
def sitl_port(tmp_path: Path) -> Iterator[int]:
    """One simulated PX4 (``swarmsearch sitl``, 4x real time) sending to a free loopback port."""
    port = free_udp_port()
    with open(tmp_path / "sitl.out", "wb") as out:
        proc = subprocess.Popen([sys.executable, "-m", "sitl_bridge", "sitl", "--scenario", "paper", "--vehicles", "1",
                                 "--speed", "4", "--base-port", str(port), "--target-host", "127.0.0.1",
                                 "--bind-host", "127.0.0.1", "--bind-base-port", "0", "--gcs-bind-base-port", "0",
                                 "--tlog-dir", str(tmp_path)], cwd=REPO, stdout=out, stderr=subprocess.STDOUT)
    try:
        yield port
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=15)


@pytest.mark.network
@pytest.mark.parametrize("backend", ["mavsdk", "pymavlink"])
def test_fly_offboard_reaches_altitude_and_flies_north(sitl_port: int, backend: str) -> None:
    lines = _example("fly_offboard.py", "--connect", f"udpin://127.0.0.1:{sitl_port}", "--backend", backend,
                     "--altitude-m", "20", "--north-m", "10")
    flown = json.loads(lines[-1])
    assert flown["altitude_m"] == pytest.approx(20.0, abs=1.0)
    assert 10.0 <= flown["north_m"] < 25.0
    assert flown["mode"] == "HOLD"


@pytest.mark.network
def test_publish_radar_reaches_the_agents_bus_validated() -> None:
    swarm_id, port = f"example-{uuid.uuid4().hex[:8]}", free_tcp_port()
    conf = zenoh_config(listen=[f"tcp/127.0.0.1:{port}"], multicast_scouting=False)
    got: list = []
    with SwarmBus(swarm_id, 0, config=conf) as bus:
        driver = subprocess.Popen([sys.executable, str(EXAMPLES / "publish_radar.py"), "--swarm-id", swarm_id,
                                   "--uav", "0", "--zenoh-connect", f"tcp/127.0.0.1:{port}", "--scans", "30",
                                   "--period-s", "0.2"], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        try:
            wait_until(lambda: got.extend(m for m, _ in bus.poll_radar()) or got, 30.0, "a scan from the driver")
            assert driver.wait(60) == 0, driver.stderr.read() if driver.stderr else ""
        finally:
            if driver.poll() is None:
                driver.kill()
                driver.wait(10)
        got.extend(m for m, _ in bus.poll_radar())
        dropped = bus.stats()["dropped"]
    assert sum(dropped.values()) == 0, dropped
    scan = got[0]
    assert scan.uav == 0 and [d.kind for d in scan.detections] == ["obstacle", "target"]
    obstacle, target = scan.detections
    assert obstacle.pos_ned_m == (70.0, 60.0, -25.0) and obstacle.radius_m == 5.0 and obstacle.sensor_id == 7
    assert obstacle.vel_ned_m_s == (0.0, 2.0, 0.0) and target.pos_ned_m == (130.0, 20.0, -15.0)
    assert 1 <= len(got) <= 30


def test_evaluate_policy_prints_a_success_rate_for_the_episodes_asked() -> None:
    lines = _example("evaluate_policy.py", "--scenario", "paper", "--policy", "paper", "--episodes", "20")
    results = {r["policy"]: r for r in map(json.loads, lines)}
    assert sorted(results) == ["lawnmower", "paper"]
    assert all(r["episodes"] == 20 for r in results.values())
    low, high = results["paper"]["success_ci95"]
    assert results["paper"]["success_rate"] >= 0.95 and low <= results["paper"]["success_rate"] <= high
    assert results["paper"]["collisions_per_episode"] == 0.0


@pytest.mark.slow
@pytest.mark.timeout(450)
def test_train_sb3_onnx_trains_exports_and_flies(tmp_path: Path) -> None:
    """Stable-Baselines3 PPO (a small seeded budget) -> ONNX -> one agent of ``swarmsearch swarm``
    flying it: the model fits the scenario and every decision is the model's (none refused)."""
    pytest.importorskip("stable_baselines3")
    pytest.importorskip("onnxruntime")
    from policy.runtime.loading import load_deployable_policy
    from sim.scenario import load_scenario
    from sitl_bridge.agent.eventlog import read_events

    lines = _example("train_sb3_onnx.py", "--timesteps", "1024", "--seed", "0", "--vehicles", "1",
                     "--out", str(tmp_path), timeout_s=400.0)
    assert f"exported {tmp_path / 'policy.onnx'}" in lines
    policy = load_deployable_policy(str(tmp_path / "policy.onnx"), load_scenario("paper"))
    assert policy.contract.n_agents is None and policy.contract.recommended_mode == "sampled"
    report = json.loads((tmp_path / "swarm" / "report.json").read_text())
    assert report["agents_failed"] == [] and report["vehicles"] == 1
    records = read_events(tmp_path / "swarm" / "agent0.jsonl")
    summary = next(r for r in records if r["kind"] == "summary")
    assert summary["steps"] > 10 and summary["policy_refusals"] == 0 and not summary["torch_imported"]
    assert next(r for r in records if r["kind"] == "policy")["source"] == "onnx"
