"""The swarm report's figures on hand-made world truth and tlogs, against closed forms."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sitl_bridge.agent.exit_codes import EXIT_VEHICLE_FAILED
from sitl_bridge.bus.messages import TargetTruth, VehicleTruth, WorldMessage
from sitl_bridge.mavlink.tlog import TlogWriter
from sitl_bridge.swarm.report import (
    AgentResult,
    build_report,
    min_separation_m,
    path_lengths_m,
    read_world_log,
    world_arrays,
)
from sitl_bridge.swarm.tlogs import read_tlog


def _world(t: float, a: tuple, b: tuple, found: tuple[bool, bool]) -> WorldMessage:
    return WorldMessage(stamp_s=t, vehicles=(VehicleTruth(0, a, (0.0, 0.0, 0.0)), VehicleTruth(1, b, (0.0, 0.0, 0.0))),
                        targets=(TargetTruth((0.0, 0.0, -5.0), found[0]), TargetTruth((9.0, 9.0, -5.0), found[1])))


MESSAGES = [
    _world(1000.0, (0.0, 0.0, 0.0), (0.0, 30.0, 0.0), (False, False)),     # both on the ground
    _world(1001.0, (0.0, 0.0, -10.0), (0.0, 30.0, -10.0), (False, False)),  # climbed 10 m
    _world(1002.0, (3.0, 4.0, -10.0), (0.0, 20.0, -10.0), (True, False)),   # moved 5 m and 10 m
    _world(1003.5, (6.0, 8.0, -10.0), (0.0, 12.0, -10.0), (True, True)),    # 5 m and 8 m more: all found
    _world(1004.0, (6.0, 8.0, -10.0), (0.0, 12.0, -10.0), (True, True)),
]


def test_path_length_and_separation_closed_forms() -> None:
    _, pos = world_arrays(MESSAGES, 2)
    assert path_lengths_m(pos) == pytest.approx([20.0, 28.0])
    # airborne gaps: 30, hypot(3, 16), hypot(6, 4) twice
    assert min_separation_m(pos) == pytest.approx((6.0**2 + 4.0**2) ** 0.5)
    assert min_separation_m(pos[:1]) is None  # nobody aloft


def _agents(codes: list[int | None]) -> list[AgentResult]:
    return [AgentResult(i, f"exit code {c}", c, {"outcome": "complete", "steps": 9, "targets_found": 2,
                                                 "latency_ms_p50": 1.0 + i, "latency_ms_p99": 3.0 * (i + 1)}
                        if c in (0, 1) else None) for i, c in enumerate(codes)]


def test_report_success_needs_targets_no_collision_and_healthy_agents() -> None:
    logs = [[{"kind": "decision", "t_s": 1001.5}], [{"kind": "decision", "t_s": 1001.0}]]
    common = {"scenario_name": "hand", "n_vehicles": 2, "messages": MESSAGES, "world_refused": 0, "tlogs": [],
              "agent_logs": logs, "run": {}}
    ok = build_report(stats={"crashes": 0}, agents=_agents([0, 0]), **common)
    assert ok["success"] is True and ok["targets_found"] == ok["targets_total"] == 2
    assert ok["time_to_find_all_s"] == pytest.approx(3.5)
    assert ok["search_time_to_find_all_s"] == pytest.approx(2.5)  # from the first decision at 1001.0
    assert ok["latency_ms_p50_max"] == 2.0 and ok["latency_ms_p99_max"] == 6.0
    crashed = build_report(stats={"crashes": 1}, agents=_agents([0, 0]), **common)
    assert crashed["success"] is False and crashed["mission_complete"] is False
    lost = build_report(stats={"crashes": 0}, agents=_agents([0, -9]), **common)
    assert lost["success"] is False and lost["mission_complete"] is True and lost["agents_failed"] == [1]
    timed_out = build_report(stats={"crashes": 0}, agents=_agents([0, 1]), **common)
    assert timed_out["agents_failed"] == [] and timed_out["success"] is True  # a time limit is no crash
    refused = build_report(stats={"crashes": 0}, agents=_agents([0, 2]), **common)
    assert refused["agents_failed"] == [1] and refused["success"] is False
    partial = build_report(stats={"crashes": 0}, agents=_agents([0, 0]), **{**common, "messages": MESSAGES[:3]})
    assert partial["targets_found"] == 1 and partial["time_to_find_all_s"] is None and not partial["success"]
    json.dumps(ok, allow_nan=False)


def test_a_planned_vehicle_failure_is_no_failed_mission_when_the_server_failed_that_vehicle() -> None:
    common = {"scenario_name": "hand", "n_vehicles": 2, "messages": MESSAGES, "world_refused": 0, "tlogs": [],
              "agent_logs": [[], []], "run": {}}
    latency = {"latency_ms_p50": 1.0, "latency_ms_p99": 2.0}
    left = [AgentResult(0, "exit code 0", 0, {"outcome": "complete", "steps": 9, **latency}),
            AgentResult(1, "exit code 3", EXIT_VEHICLE_FAILED, {"outcome": "vehicle failed", "steps": 4, **latency})]
    record = {"uav": 1, "time_s": 1.5, "step": 3, "pos_ned_m": [0.0, 20.0, -10.0]}
    planned = build_report(stats={"crashes": 0, "uav_failures": [record]}, agents=left, **common)
    assert planned["uav_failures"] == [record]
    assert planned["success"] is True and planned["agents_failed"] == []
    assert planned["agents"][1]["outcome"] == "vehicle failed" and planned["agents"][1]["exit_code"] == 3
    unplanned = build_report(stats={"crashes": 0, "uav_failures": []}, agents=left, **common)
    assert unplanned["success"] is False and unplanned["agents_failed"] == [1]  # the server failed no vehicle
    other = build_report(stats={"crashes": 0, "uav_failures": [{**record, "uav": 0}]}, agents=left, **common)
    assert other["agents_failed"] == [1]  # the failed vehicle was another one
    missing = build_report(stats=None, agents=_agents([0, 0]), **common)
    assert missing["uav_failures"] == [] and set(planned) == set(missing)  # the same keys either way
    unfound = build_report(stats={"crashes": 0, "uav_failures": [record]}, agents=left,
                           **{**common, "messages": MESSAGES[:3]})
    assert unfound["success"] is False  # the survivors must still find every target
    json.dumps(planned, allow_nan=False)


def test_world_log_skips_torn_and_invalid_lines(tmp_path: Path) -> None:
    path = tmp_path / "world.jsonl"
    lines = [json.dumps(m.to_json()) for m in MESSAGES[:2]] + ['{"schema": "swarmsearch.world/1", "stamp', "[]"]
    path.write_text("\n".join(lines) + "\n")
    messages, refused = read_world_log(path)
    assert [m.stamp_s for m in messages] == [1000.0, 1001.0] and refused == 2


def test_tlog_reader_splits_own_texts_from_client_commands(tmp_path: Path) -> None:
    vehicle = mavlink.MAVLink(None, srcSystem=3, srcComponent=1)
    client = mavlink.MAVLink(None, srcSystem=245, srcComponent=190)
    path = tmp_path / "vehicle3.tlog"
    with TlogWriter(path) as tlog:
        tlog.write(vehicle.heartbeat_encode(2, 12, 0, 0, 3).pack(vehicle), 1_000_000)
        tlog.write(vehicle.statustext_encode(2, b"Failsafe: offboard signal lost, Hold").pack(vehicle), 2_000_000)
        tlog.write(vehicle.statustext_encode(0, b"Crash: collided with obstacle 1").pack(vehicle), 2_500_000)
        tlog.write(client.command_long_encode(3, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(client), 3_000_000)
        tlog.write(client.command_long_encode(3, 1, 512, 0, 33, 0, 0, 0, 0, 0, 0).pack(client), 3_100_000)
        tlog.write(client.set_position_target_local_ned_encode(0, 3, 1, 1, 3527, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0)
                   .pack(client), 3_200_000)
        tlog.write(client.statustext_encode(2, b"Failsafe from a client").pack(client), 3_300_000)
    with open(path, "ab") as handle:
        handle.write(b"\x00" * 8 + b"\xfd\x09")  # a torn last record
    summary = read_tlog(path, 3)
    assert summary.frames == 7 and summary.frames_received == 4
    assert [(t.t_s, t.text) for t in summary.failsafes()] == [(2.0, "Failsafe: offboard signal lost, Hold")]
    assert [t.text for t in summary.crashes()] == ["Crash: collided with obstacle 1"]
    assert summary.commands_received == {400: 1, 512: 1} and summary.moving_commands() == 1
    assert summary.setpoints_received == {"SET_POSITION_TARGET_LOCAL_NED": 1}


def test_swarm_sampled_reaches_every_agent_command_line_with_the_swarm_seed(tmp_path) -> None:
    from sitl_bridge.cli import build_parser
    from sitl_bridge.swarm.argv import ZenohArgs
    from sitl_bridge.swarm.launcher import SwarmConfig, _agent_argv

    config = SwarmConfig(scenario="paper", seed=5, sampled=True)
    hub = ZenohArgs.via_hub("tcp/127.0.0.1:7447")
    argv = _agent_argv(config, 2, "paper", 14540, "s", 0.0, hub, tmp_path)
    agent_args = build_parser().parse_args(argv[argv.index("agent"):])
    assert agent_args.sampled and agent_args.sample_seed == 5 and agent_args.uav == 2
    greedy = _agent_argv(SwarmConfig(scenario="paper", seed=5), 2, "paper", 14540, "s", 0.0, hub, tmp_path)
    assert not build_parser().parse_args(greedy[greedy.index("agent"):]).sampled
