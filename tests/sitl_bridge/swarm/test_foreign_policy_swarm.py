"""Policies from elsewhere flown by ``swarmsearch swarm`` (real server, agents, MAVLink, zenoh):
the shipped ``paper`` policy exported to ONNX flies the paper mission through ONNX Runtime (no
torch in the agents; to success whenever the machine holds real time), and a Python policy
whose ``act`` raises makes its agent hold, log and count every refusal, and end at its mission
time limit, not crash."""

from __future__ import annotations

import pytest

from sitl_bridge.agent.eventlog import read_events
from tests.harness.swarm_harness import agent_summary, run_paper_swarm

pytest.importorskip("onnxruntime")
pytestmark = [pytest.mark.network, pytest.mark.timeout(400)]


@pytest.mark.slow
def test_an_exported_onnx_model_flies_the_paper_mission(tmp_path) -> None:
    pytest.importorskip("torch")
    from policy.runtime.numpy_runtime import PolicyRuntime
    from policy.train.onnx_export import export_onnx

    model = export_onnx(PolicyRuntime.from_file("paper"), tmp_path / "paper.onnx")
    rc, report = run_paper_swarm(tmp_path / "run", "--policy", str(model))
    assert report["agents_failed"] == [] and report["collisions"] == 0, report
    assert sum(report["path_length_m"]) > 10.0, "the UAVs flew the model's setpoints"
    if report.get("holds_real_time"):  # a machine too loaded to hold real time cannot fly the mission
        assert rc == 0 and report["success"] and report["targets_found"] == report["targets_total"] == 3, report
    for uav in range(4):
        summary = agent_summary(tmp_path / "run", uav)
        assert summary["policy_refusals"] == 0 and not summary["torch_imported"]
    start = next(r for r in read_events(tmp_path / "run" / "agent0.jsonl") if r["kind"] == "policy")
    assert start["source"] == "onnx" and start["mode"] == "greedy"


@pytest.mark.slow
def test_a_python_policy_that_raises_holds_and_is_counted_never_crashes(tmp_path) -> None:
    rc, report = run_paper_swarm(tmp_path / "run", "--vehicles", "1", "--policy",
                        "python:tests.harness.python_policies:make_raising_act")
    assert rc == 1 and not report["success"]
    (agent,) = report["agents"]
    assert agent["exit_code"] == 1 and agent["outcome"] == "time limit", agent
    summary = agent_summary(tmp_path / "run", 0)
    assert summary["policy_refusals"] == summary["steps"] > 0
    records = read_events(tmp_path / "run" / "agent0.jsonl")
    refused = [r for r in records if r["kind"] == "policy" and r["event"] == "refused"]
    assert len(refused) == summary["steps"] and "policy exploded" in refused[0]["reason"]
    assert all(r["vel_ned_m_s"] == [0.0, 0.0, 0.0] for r in records if r["kind"] == "decision")
