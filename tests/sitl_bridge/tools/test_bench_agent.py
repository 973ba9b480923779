"""The agent bench: its setpoint-stream figure on a tlog with known arrival times, its memory
breakdown, and the sim-to-SITL gap on one real mission."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sitl_bridge.mavlink.tlog import TlogWriter
from sitl_bridge.tools.bench.agent_bench import setpoint_stream
from tests.harness.swarm_harness import REPO


def _frame(sysid: int, msg: mavlink.MAVLink_message) -> bytes:
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1)
    return bytes(msg.pack(mav))


def test_rate_and_longest_gap_count_only_setpoints_sent_to_the_vehicle(tmp_path: Path) -> None:
    setpoint = mavlink.MAVLink_set_position_target_local_ned_message(0, 1, 1, 1, 2503, 0, 0, 0, 1, 0, 0,
                                                                     0, 0, 0, 0, 0)
    telemetry = mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3)
    times = [0.0, 0.05, 0.10, 0.15, 0.45, 0.50]  # one 300 ms gap
    path = tmp_path / "vehicle1.tlog"
    with TlogWriter(path) as tlog:
        for t in times:
            tlog.write(_frame(255, setpoint), int((1_000_000 + t) * 1e6))
            tlog.write(_frame(1, telemetry), int((1_000_000 + t) * 1e6) + 10)  # the vehicle's own: ignored
        tlog.write(_frame(1, setpoint), int((1_000_000 + 0.7) * 1e6))  # sent by the vehicle: ignored
    stream = setpoint_stream(path, sysid=1)
    assert stream["setpoints"] == 6
    assert abs(stream["setpoint_rate_hz"] - 5 / 0.5) < 1e-6
    assert abs(stream["setpoint_max_gap_ms"] - 300.0) < 1e-3


def test_memory_breakdown_loads_onnxruntime_only_for_an_onnx_policy_and_never_onnx_or_torch(tmp_path: Path) -> None:
    pytest.importorskip("onnxruntime")
    pytest.importorskip("onnx")
    from sitl_bridge.tools.bench.agent_memory import STAGES, measure_in_subprocess
    from tests.policy.runtime.onnx_models import linear_model

    npz = measure_in_subprocess("paper", "pymavlink")
    onnx = measure_in_subprocess(str(linear_model(tmp_path / "m.onnx")), "mavsdk")
    for result in (npz, onnx):
        assert [s["stage"] for s in result["stages"]] == list(STAGES)
        assert all(s["rss_mb"] > 0 for s in result["stages"]) and not result["torch_imported"]
        assert not result["onnx_imported"], "metadata comes from onnxruntime's get_modelmeta, not the onnx package"
    assert not npz["onnxruntime_imported"] and onnx["onnxruntime_imported"]


@pytest.mark.parametrize(("policy", "scenario"), [("bayes-advised", "attrition"), ("large-teams", "large")])
def test_memory_breakdown_decides_as_the_agent_does_for_team_advisors_and_the_peer_pool(
        policy: str, scenario: str, tmp_path: Path) -> None:
    """The policy stage makes its decision through the agent's decision maker: a bayes-search
    advisor gets its team picture first and a pooled policy its pooled peers (both failed when
    the stage called the policy with the bare observation)."""
    from sim.scenario import load_scenario
    from sitl_bridge.tools.bench.agent_memory import STAGES, measure_in_subprocess
    from tests.policy.advised_artifacts import save_copying_policy

    if policy == "bayes-advised":  # a policy file whose advisor is bayes-search
        policy = str(save_copying_policy(tmp_path / "bayes.npz", load_scenario(scenario), advisor="bayes-search"))
    result = measure_in_subprocess(policy, "pymavlink", scenario)
    assert [s["stage"] for s in result["stages"]] == list(STAGES) and not result["torch_imported"]


@pytest.mark.network
@pytest.mark.slow
def test_the_gap_bench_sets_real_missions_against_the_same_policy_in_the_environment(tmp_path: Path) -> None:
    """``bench agent --gap-runs``: one real paper mission (server, 4 agents over MAVSDK and zenoh)
    and the environment's figures for the same policy; the gap fields agree with each other."""
    proc = subprocess.run([sys.executable, "-m", "sitl_bridge", "bench", "agent", "--scenario", "paper", "--seconds",
                           "4", "--tracking-runs", "0", "--gap-runs", "1", "--speed", "4", "--json", "--out",
                           str(tmp_path)], cwd=REPO, capture_output=True, text=True, timeout=500, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    gap = json.loads(proc.stdout.strip().splitlines()[-1])["gap"]
    assert gap["runs"] == 1 and gap["success_rate"] in (0.0, 1.0) and gap["env_episodes"] == 1000
    assert 0.9 <= gap["env_success_rate"] <= 1.0  # paper.npz: 100 % in its own figures
    assert gap["success_gap_points"] == pytest.approx(100.0 * (gap["success_rate"] - gap["env_success_rate"]))
    low, high = gap["success_ci95"]
    assert low <= gap["success_rate"] <= high
    if gap["success_rate"] == 1.0:
        ratio = gap["sitl_mean_time_to_find_all_s"] / gap["env_mean_time_to_find_all_s"]
        assert gap["time_ratio"] == pytest.approx(ratio)
    assert (tmp_path / "gap0" / "report.json").exists()


@pytest.mark.network
@pytest.mark.slow
@pytest.mark.timeout(600)
def test_ctrl_c_during_a_gap_mission_stops_the_whole_bench(tmp_path: Path) -> None:
    """SIGINT while the first of three gap missions flies: that swarm stops, the other two never
    start (each mission's launcher used to take the signal as the end of its own mission only,
    and the bench went on to the next), the result says interrupted over 0 missions, exit 130."""
    from sitl_bridge.agent.eventlog import read_events
    from tests.harness.waiting import interrupt_when_ready

    def deciding(events: Path) -> bool:
        return events.exists() and any(r["kind"] == "decision" for r in read_events(events))

    returncode, stdout, stderr = interrupt_when_ready(
        [sys.executable, "-m", "sitl_bridge", "bench", "agent", "--scenario", "paper", "--seconds", "3",
         "--tracking-runs", "0", "--gap-runs", "3", "--speed", "4", "--json", "--out", str(tmp_path)],
        lambda: deciding(tmp_path / "gap0" / "agent0.jsonl"), "gap mission 0 to decide", cwd=str(REPO),
        ready_timeout_s=400.0)
    assert returncode == 130, stderr[-3000:]
    result = json.loads(stdout.strip().splitlines()[-1])
    assert result["interrupted"] is True and result["gap"]["interrupted"] is True and result["gap"]["runs"] == 0
    assert result["latency_ms_p99"] > 0  # the stream measured before the gap is kept
    assert not (tmp_path / "gap1").exists() and "2 missions not flown" in stderr
