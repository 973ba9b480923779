"""Planned UAV failures through the simulated autopilots (issue 12, ``[attrition]``).

The server fails the UAVs the simulator's own draw picks (:func:`sim.attrition.draw_failure_steps`,
seeded, inside the window), at step k's simulated second ``k * step_s``; a failed vehicle stops its
motors, falls, lands and disarms where it is and never moves again, says MAV_STATE_EMERGENCY in
every HEARTBEAT and once in a STATUSTEXT, refuses commands and ignores setpoints (both
personalities, over real MAVLink on loopback), and counts neither as a collision nor as a searcher.
"""

from __future__ import annotations

import json
import math
import signal
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from sim.layout import reset_worlds
from sim.scenario import load_scenario
from sim.state import allocate_state
from sitl_bridge.autopilot.vehicle_failure import FAILURE_TEXT
from sitl_bridge.mavlink.dialects import ARDUPILOT
from sitl_bridge.sitl.failures import PlannedFailure, planned_failures
from sitl_bridge.sitl.fleet import Fleet, FleetConfig
from sitl_bridge.sitl.radar import scan
from sitl_bridge.sitl.world_truth import ScenarioWorld
from sitl_bridge.swarm.argv import sitl_argv
from sitl_bridge.swarm.processes import python_module_argv
from tests.harness.ports import free_udp_port
from tests.harness.sitl_harness import MavClient, running_sitl
from tests.harness.waiting import wait_until

REPO = Path(__file__).resolve().parents[3]
SMALL = REPO / "tests" / "scenarios" / "attrition-small.toml"
EMERGENCY, ACTIVE = mavlink.MAV_STATE_EMERGENCY, mavlink.MAV_STATE_ACTIVE
FAILED = mavlink.MAV_RESULT_FAILED
ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED


def _server_world_rng(seed: int) -> np.random.Generator:
    """The Generator ``swarmsearch sitl --seed SEED`` lays its world out with."""
    return np.random.default_rng(np.random.SeedSequence(seed).spawn(2)[0])


# ----------------------------------------------------------------------------- the plan

@pytest.mark.parametrize("seed", [0, 1, 7])
def test_the_plan_is_the_simulators_own_seeded_draw_inside_the_window(seed: int) -> None:
    scenario = load_scenario("attrition")
    world = ScenarioWorld(scenario, np.random.default_rng(seed))
    state = allocate_state(scenario, 1)
    reset_worlds(scenario, state, np.array([0]), np.random.default_rng(seed))  # the env's reset, same draws
    steps = world.failure_steps()
    assert np.array_equal(steps, state.uav_failure_step[0])
    assert np.array_equal(steps, ScenarioWorld(scenario, np.random.default_rng(seed)).failure_steps())
    first, last = scenario.attrition.window_steps(scenario.episode.time_limit_steps)
    failing = steps[steps >= 0]
    assert len(failing) == scenario.attrition.n_failures == 2
    assert np.all((failing >= first) & (failing <= last)), (steps, first, last)
    plan = planned_failures(scenario, steps, scenario.n_uav)
    assert [(f.uav, f.step) for f in sorted(plan, key=lambda f: f.uav)] == [
        (int(u), int(steps[u])) for u in np.flatnonzero(steps >= 0)]
    assert all(f.time_s == f.step * scenario.space.step_s for f in plan)
    assert [f.time_s for f in plan] == sorted(f.time_s for f in plan)


def test_seeds_draw_different_plans_and_no_attrition_plans_none() -> None:
    scenario = load_scenario("attrition")
    plans = {tuple(ScenarioWorld(scenario, np.random.default_rng(s)).failure_steps().tolist()) for s in range(6)}
    assert len(plans) > 1
    large = load_scenario("large")
    assert planned_failures(large, ScenarioWorld(large, np.random.default_rng(0)).failure_steps(), 8) == ()


def test_a_plan_for_uavs_the_server_does_not_fly_is_left_out_or_refused() -> None:
    scenario = load_scenario("attrition")
    steps = np.array([-1, -1, -1, -1, -1, 120, -1, 250])
    assert [f.uav for f in planned_failures(scenario, steps, 6)] == [5]
    with pytest.raises(ValueError, match="does not have"):
        FleetConfig(scenario, 6, failures=(PlannedFailure(7, 250, 125.0),))
    with pytest.raises(ValueError, match="planned failure"):
        PlannedFailure(0, -3, -1.5)


@pytest.mark.network
def test_the_sitl_command_fails_the_planned_vehicle_at_its_step_and_records_it(tmp_path: Path) -> None:
    seed, rate_hz = 3, 20.0
    scenario = load_scenario(SMALL)
    steps = ScenarioWorld(scenario, _server_world_rng(seed)).failure_steps()
    (uav,) = np.flatnonzero(steps >= 0).tolist()
    stats_path = tmp_path / "stats.json"
    cmd = python_module_argv(sitl_argv(scenario=str(SMALL), speed=20.0, rate_hz=rate_hz, seed=seed,
                                       base_port=free_udp_port(), bind_host="127.0.0.1", bind_base_port=0,
                                       gcs_bind_base_port=0, duration=300.0, stats_json=stats_path), verbose=1)
    log_path = tmp_path / "sitl.log"
    # The server runs until it has failed the vehicle (its log says so), however slowly this
    # machine lets it run, then stops on SIGTERM and writes its statistics.
    with log_path.open("w") as log_file:
        server = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.DEVNULL, stderr=log_file, text=True)
        try:
            wait_until(lambda: "failed as planned" in log_path.read_text() or server.poll() is not None,
                       timeout_s=240.0, what="the server's planned-failure log line")
            server.send_signal(signal.SIGTERM)
            assert server.wait(timeout=60) == 0, log_path.read_text()[-2000:]
        finally:
            if server.poll() is None:
                server.kill()
                server.wait()
    stderr = log_path.read_text()
    stats = json.loads(stats_path.read_text())
    due_s = int(steps[uav]) * scenario.space.step_s
    assert stats["sim_time_s"] >= due_s, f"the server ran only {stats['sim_time_s']:.1f} s"
    (record,) = stats["uav_failures"]
    assert (record["uav"], record["step"]) == (uav, int(steps[uav]))
    assert due_s - 1e-6 <= record["time_s"] <= due_s + 1.0 / rate_hz + 1e-6
    assert stats["crashes"] == 0
    assert "failed as planned" in stderr


# ----------------------------------------------------------------------------- over MAVLink

def _take_off(c: MavClient, autopilot: str, alt_m: float) -> None:
    c.wait_type("HEARTBEAT", lambda m: m.system_status == mavlink.MAV_STATE_STANDBY, timeout_s=20)
    takeoff = mavlink.MAV_CMD_NAV_TAKEOFF
    if autopilot == "px4":
        c.conn.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", alt_m, mavlink.MAV_PARAM_TYPE_REAL32)
        c.wait_type("PARAM_VALUE", lambda m: m.param_id == "MIS_TAKEOFF_ALT" and m.param_value == alt_m)
        assert c.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_ACCEPTED
        assert c.command(takeoff, *([math.nan] * 7)) == mavlink.MAV_RESULT_ACCEPTED
    else:
        guided = ARDUPILOT.custom_mode("GUIDED")
        assert c.command(mavlink.MAV_CMD_DO_SET_MODE, 1, guided, 0) == mavlink.MAV_RESULT_ACCEPTED
        assert c.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_ACCEPTED
        assert c.command(takeoff, 0, 0, 0, math.nan, 0, 0, alt_m) == mavlink.MAV_RESULT_ACCEPTED


@pytest.mark.network
@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_a_failed_vehicle_says_emergency_falls_in_place_stays_and_refuses(client: MavClient, autopilot: str) -> None:
    fail_s, alt_m = 20.0, 10.0
    with running_sitl([client.port], speed=4.0, autopilot=autopilot,
                      failures=(PlannedFailure(0, 40, fail_s),)) as server:
        _take_off(client, autopilot, alt_m)
        client.wait(lambda m: -server.fleet.batch.pos_ned_m[0, 2] > alt_m - 0.5, timeout_s=30)
        assert server.sim_time_s < fail_s, "took off too late to see the failure in the air"
        assert client.last["HEARTBEAT"].system_status == ACTIVE
        # the failure, at its time: EMERGENCY in every heartbeat from then on, one STATUSTEXT
        client.wait_type("HEARTBEAT", lambda m: m.system_status == EMERGENCY, timeout_s=30)
        (record,) = server.fleet.failure_records
        assert fail_s - 1e-6 <= record.time_s <= fail_s + server.dt_s + 1e-6
        assert -record.pos_ned_m[2] > alt_m - 0.5  # it failed in the air
        if FAILURE_TEXT not in client.texts:  # it may come before or after the first EMERGENCY heartbeat
            client.wait_type("STATUSTEXT", lambda m: m.text == FAILURE_TEXT, timeout_s=10)
        (text,) = [m for m in client.statustexts if m.text == FAILURE_TEXT]
        assert text.severity in (mavlink.MAV_SEVERITY_EMERGENCY, mavlink.MAV_SEVERITY_CRITICAL)
        # it falls where it is (drag only: a few metres at most) and disarms on the ground
        def landed_and_disarmed(m: Any) -> bool:
            return not m.base_mode & ARMED and bool(server.fleet.batch.on_ground[0])

        landed = client.wait_type("HEARTBEAT", landed_and_disarmed, timeout_s=20)
        assert landed.system_status == EMERGENCY
        rest = server.fleet.batch.pos_ned_m[0].copy()
        assert rest[2] == 0.0 and math.dist(rest[:2], record.pos_ned_m[:2]) < 3.0
        # it refuses to be flown again: commands FAILED, setpoints and SET_MODE ignored
        assert client.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == FAILED
        assert client.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, alt_m) == FAILED
        assert client.command(mavlink.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1) == FAILED
        mode = client.last["HEARTBEAT"].custom_mode
        client.conn.mav.set_mode_send(1, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode)
        later = server.sim_time_s + 3.0
        hb = client.wait_type("HEARTBEAT", lambda m: server.sim_time_s > later, every=lambda: client.velocity(3, 2, -2),
                              timeout_s=20)
        assert hb.system_status == EMERGENCY and not hb.base_mode & ARMED
        assert np.array_equal(server.fleet.batch.pos_ned_m[0], rest), "a failed vehicle moved again"
        assert client.texts.count(FAILURE_TEXT) == 1
        assert server.vehicles[0].handler.ignored["vehicle_failed"] >= 4
        assert server.fleet.crashes == 0


# ----------------------------------------------------------------------------- no collision, no searcher

def test_a_failed_vehicle_is_neither_a_collision_nor_a_searcher() -> None:
    """Vehicle 1 fails right above hovering vehicle 0 and falls through it; vehicle 2 fails above
    an obstacle and falls through it; neither counts as a crash, the world is told they do not
    fly, and their radar scans are empty while vehicle 0, beside them, sees the target."""
    scenario = load_scenario("paper")
    world = ScenarioWorld(scenario, np.random.default_rng(0))
    fleet = Fleet(FleetConfig(scenario, 3, origin="scenario",
                              failures=(PlannedFailure(1, 2, 1.0), PlannedFailure(2, 2, 1.0))), world)
    obstacle = world.obstacles_ned_m()[0][0]  # paper p_o1, static, 5 m radius
    target = world.targets_ned_m()[0]
    b = fleet.batch
    for ap in fleet.autopilots:  # in the air and holding (what the autopilot flies is beside the point)
        ap.state.armed = ap.state.airborne = True
    b.on_ground[:] = False
    b.pos_ned_m[0] = target + np.array([0.0, 0.0, -3.0])  # hovering beside the target, 3 m above it
    b.pos_ned_m[1] = b.pos_ned_m[0] + np.array([0.0, 0.0, -8.0])  # right above vehicle 0
    b.pos_ned_m[2] = obstacle + np.array([0.0, 0.0, -10.0])  # right above the obstacle
    now, dt = 0.0, 0.01
    while now < 6.0:
        fleet.step(now, dt)
        now += dt
        if 1.2 < now < 1.3:  # falling: the world is told they do not fly
            assert world.state.uav_active[0].tolist() == [True, False, False]
            assert -b.pos_ned_m[1, 2] > 1.0
    assert fleet.failed.tolist() == [False, True, True]
    assert b.on_ground[1] and b.on_ground[2] and not b.on_ground[0]
    assert fleet.crashes == 0 and not any(ap.state.crashed for ap in fleet.autopilots)
    active = np.array([not ap.out_of_action for ap in fleet.autopilots])
    assert active.tolist() == [True, False, False]
    b.pos_ned_m[1] = b.pos_ned_m[0]  # even beside the target a failed vehicle sees nothing
    seen = np.zeros(3, int)
    for _ in range(20):
        for msg in scan(world, b.pos_ned_m, active, 0.0, np.random.default_rng(1)):
            seen[msg.uav] += sum(d.kind == "target" for d in msg.detections)
    assert seen[0] > 0 and seen[1] == 0 and seen[2] == 0
