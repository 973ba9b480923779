"""The autopilot state machine without sockets: arming, takeoff, modes, offboard and its
loss failsafe, land, RTL, geofence, collisions and auto-disarm (simulated time only)."""

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from tests.harness.sitl_harness import PX4_HOLD, PX4_LAND, PX4_OFFBOARD, PX4_RTL, PX4_TAKEOFF, FleetHarness

ARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM
OK = mavlink.MAV_RESULT_ACCEPTED
REJECTED = mavlink.MAV_RESULT_TEMPORARILY_REJECTED


def test_arming_refused_before_ready_then_accepted():
    h = FleetHarness(ready_after_s=2.0)
    h.run(0.5)
    assert h.command(ARM, 1) == REJECTED
    assert not h.ap().state.armed
    assert any("not ready" in t for t in h.ap().state.texts)
    h.run(2.0)
    assert h.command(ARM, 1) == OK
    assert h.ap().state.armed


def test_takeoff_climbs_to_mis_takeoff_alt_then_holds():
    h = FleetHarness()
    h.ap().params.set("MIS_TAKEOFF_ALT", 6.0)
    h.run(1.1)
    assert h.command(ARM, 1) == OK
    assert h.command(mavlink.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 7)) == OK
    assert h.custom_mode() == PX4_TAKEOFF
    h.run(1.0)
    assert h.ap().landed_state() == mavlink.MAV_LANDED_STATE_TAKEOFF
    # climbing at MPC_TKO_SPEED (1.5 m/s)
    assert -h.fleet.batch.vel_ned_m_s[0, 2] == pytest.approx(1.5, abs=0.1)
    h.run_until(lambda: h.custom_mode() == PX4_HOLD, 20.0)
    h.run(3.0)
    assert -h.pos()[2] == pytest.approx(6.0, abs=0.1)
    assert h.ap().landed_state() == mavlink.MAV_LANDED_STATE_IN_AIR
    assert h.speed() < 0.05


def test_takeoff_while_disarmed_only_switches_mode_and_climbs_once_armed():
    """PX4's Commander accepts NAV_TAKEOFF disarmed (a mode change); nothing flies until armed."""
    h = FleetHarness()
    h.run(1.1)
    assert h.command(mavlink.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 7)) == OK
    assert h.custom_mode() == PX4_TAKEOFF
    h.run(2.0)
    assert h.fleet.batch.on_ground[0] and not h.ap().state.armed
    assert h.command(ARM, 1) == OK
    h.run_until(lambda: h.custom_mode() == PX4_HOLD, 20.0)
    h.run(3.0)
    assert -h.pos()[2] == pytest.approx(2.5, abs=0.1)


def test_disarm_in_air_refused_unless_forced():
    h = FleetHarness()
    h.airborne_at(5.0)
    assert h.command(ARM, 0) == REJECTED
    assert h.ap().state.armed
    assert h.command(ARM, 0, 21196) == OK
    assert not h.ap().state.armed
    h.run(3.0)  # motors off: it falls to the ground
    assert h.fleet.batch.on_ground[0]


def test_offboard_refused_without_setpoints_accepted_with_one():
    h = FleetHarness()
    h.airborne_at(5.0)
    assert h.set_mode(6) == REJECTED
    h.velocity(1.0, 0.0, 0.0)
    assert h.set_mode(6) == OK  # MAVSDK's flow: one setpoint, then start() at once
    assert h.custom_mode() == PX4_OFFBOARD


def test_offboard_velocity_moves_the_commanded_distance():
    h = FleetHarness()
    h.airborne_at(5.0)
    start = h.pos()
    h.velocity(2.0, -1.0, 0.0)
    assert h.set_mode(6) == OK
    h.run(5.0, every=lambda: h.velocity(2.0, -1.0, 0.0))
    h.run(4.0, every=lambda: h.velocity(0.0, 0.0, 0.0))
    moved = np.subtract(h.pos(), start)
    # accelerating and braking cost the same distance, so it ends where v * t says
    assert moved[0] == pytest.approx(10.0, rel=0.05)
    assert moved[1] == pytest.approx(-5.0, rel=0.05)
    assert moved[2] == pytest.approx(0.0, abs=0.1)


def test_offboard_loss_switches_to_hold_after_com_of_loss_t_and_stops():
    h = FleetHarness()
    h.airborne_at(5.0)
    h.velocity(3.0, 0.0, 0.0)
    h.set_mode(6)
    h.run(4.0, every=lambda: h.velocity(3.0, 0.0, 0.0))
    last_setpoint = h.now_s - 0.05
    took = h.run_until(lambda: h.custom_mode() == PX4_HOLD, 3.0)
    assert h.now_s - last_setpoint == pytest.approx(1.0, abs=0.1)  # COM_OF_LOSS_T
    assert took < 1.5
    assert any("offboard" in t.lower() for t in h.ap().state.texts)
    h.run(4.0)
    assert h.speed() < 0.05


def test_com_of_loss_t_parameter_is_honoured():
    h = FleetHarness()
    h.airborne_at(5.0)
    h.ap().params.set("COM_OF_LOSS_T", 0.3)
    h.velocity(1.0, 0.0, 0.0)
    h.set_mode(6)
    took = h.run_until(lambda: h.custom_mode() == PX4_HOLD, 2.0)
    assert took == pytest.approx(0.3, abs=0.05)


def test_land_descends_lands_and_auto_disarms():
    h = FleetHarness()
    h.airborne_at(8.0)
    assert h.command(mavlink.MAV_CMD_NAV_LAND) == OK
    assert h.custom_mode() == PX4_LAND
    h.run(1.0)
    assert h.ap().landed_state() == mavlink.MAV_LANDED_STATE_LANDING
    h.run_until(lambda: not h.ap().in_air, 30.0)
    assert h.ap().state.armed
    h.run(2.1)  # COM_DISARM_LAND = 2 s
    assert not h.ap().state.armed


def test_return_to_launch_flies_home_and_lands():
    h = FleetHarness()
    h.airborne_at(5.0)
    home = h.ap().config.home_ned_m
    h.velocity(3.0, 2.0, 0.0)
    h.set_mode(6)
    h.run(4.0, every=lambda: h.velocity(3.0, 2.0, 0.0))
    assert math.dist(h.pos()[:2], home[:2]) > 8.0
    assert h.set_mode(4, 5) == OK
    assert h.custom_mode() == PX4_RTL
    h.run(2.0)
    assert -h.pos()[2] > 5.5  # climbs toward RTL_RETURN_ALT first
    h.run_until(lambda: not h.ap().in_air, 90.0)
    assert math.dist(h.pos()[:2], home[:2]) < 0.5


def test_preflight_auto_disarm_without_takeoff():
    h = FleetHarness()
    h.run(1.1)
    h.command(ARM, 1)
    h.run(9.5)
    assert h.ap().state.armed
    h.run(0.6)  # COM_DISARM_PRFLT = 10 s
    assert not h.ap().state.armed


def test_geofence_clamps_and_holds():
    h = FleetHarness()
    h.airborne_at(5.0)
    h.velocity(-4.0, 0.0, 0.0)  # south: the scenario box starts at north = 0
    h.set_mode(6)
    h.run(10.0, every=lambda: h.velocity(-4.0, 0.0, 0.0))
    assert h.custom_mode() == PX4_HOLD
    assert h.pos()[0] >= 0.0
    assert any("Geofence" in t for t in h.ap().state.texts)
    h.run(3.0)
    assert h.speed() < 0.05
    assert h.pos()[0] >= 0.0


def test_geofence_ceiling_is_the_scenario_height():
    h = FleetHarness()
    h.airborne_at(25.0)
    h.velocity(0.0, 0.0, -3.0)
    h.set_mode(6)
    h.run(6.0, every=lambda: h.velocity(0.0, 0.0, -3.0))
    top_m = 3.0 * 10.0  # paper: 3 units of 10 m
    assert -h.pos()[2] <= top_m + 1e-9
    assert h.custom_mode() == PX4_HOLD


def test_vehicles_that_meet_crash_both():
    h = FleetHarness(n=2)
    for i in (0, 1):
        h.airborne_at(5.0, i=i)
    gap_e = h.pos(1)[1] - h.pos(0)[1]
    assert gap_e > 10.0
    for i, ve in ((0, 3.0), (1, -3.0)):
        h.velocity(0.0, ve, 0.0, i=i)
        h.set_mode(6, i=i)

    def stream() -> None:
        h.velocity(0.0, 3.0, 0.0, i=0)
        h.velocity(0.0, -3.0, 0.0, i=1)

    h.run_until(lambda: h.ap(0).state.crashed, 20.0, every=stream)
    for i in (0, 1):
        ap = h.ap(i)
        assert ap.state.crashed and not ap.state.armed and not ap.in_air
        assert any(t.startswith("Crash: collided with vehicle") for t in ap.state.texts)
        assert h.fleet.batch.on_ground[i]
    assert h.command(ARM, 1) == REJECTED  # crashed: reboot required
    assert h.command(mavlink.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1) == OK
    h.run(1.5)
    assert h.command(ARM, 1) == OK


class OneSphere:
    """A world with one static obstacle (a WorldTruth)."""

    def __init__(self, centre_ned_m, radius_m):
        self.centres = np.array([centre_ned_m], dtype=float)
        self.radii = np.array([radius_m], dtype=float)

    def advance(self, dt_s):
        pass

    def observe_vehicles(self, pos_ned_m, flying):
        pass

    def obstacles_ned_m(self):
        return self.centres, self.radii


def test_flying_into_an_obstacle_crashes():
    h0 = FleetHarness()
    start = h0.ap().config.home_ned_m
    h = FleetHarness(world=OneSphere((start[0] + 15.0, start[1], -5.0), 3.0))
    h.airborne_at(5.0)
    h.velocity(3.0, 0.0, 0.0)
    h.set_mode(6)
    h.run_until(lambda: h.ap().state.crashed, 20.0, every=lambda: h.velocity(3.0, 0.0, 0.0))
    assert "Crash: collided with obstacle 0" in h.ap().state.texts
    assert h.pos()[0] == pytest.approx(start[0] + 12.0, abs=0.5)


def test_commands_to_another_system_are_ignored():
    h = FleetHarness()
    h.run(1.1)
    assert h.command(ARM, 1, target=7) is None
    assert not h.ap().state.armed
    assert h.handlers[0].ignored["other_system"] == 1
    assert h.command(ARM, 1, target=0) == OK  # broadcast is for everyone


def test_unknown_commands_are_unsupported_and_nan_params_denied():
    h = FleetHarness()
    assert h.command(mavlink.MAV_CMD_DO_SET_SERVO, 1, 1500) == mavlink.MAV_RESULT_UNSUPPORTED
    assert h.command(ARM, math.nan) == mavlink.MAV_RESULT_DENIED
    assert h.command(mavlink.MAV_CMD_DO_SET_MODE, 1, math.nan, 0) == mavlink.MAV_RESULT_DENIED
    assert h.handlers[0].rejects["invalid_value"] == 2


def test_bad_setpoints_are_rejected_and_counted():
    h = FleetHarness()
    h.airborne_at(5.0)
    for bad in (math.nan, math.inf, 1e6):
        h.velocity(bad, 0.0, 0.0)
    assert h.handlers[0].rejects["invalid_value"] == 3
    assert h.set_mode(6) == REJECTED  # none of them counts as a setpoint
