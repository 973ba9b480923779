"""The ArduCopter personality of the simulated autopilot, message by message: identity and
modes, arming checks, GUIDED takeoff above home, GUID_TIMEOUT, ArduPilot parameters,
REQUEST_DATA_STREAM, fence and GCS failsafes, and the answers to bad input."""

from __future__ import annotations

import math
import struct

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sim.scenario import load_scenario
from sitl_bridge.autopilot.arducopter_params import ArduCopterParamTable, arducopter_specs
from sitl_bridge.autopilot.encoders import MessageBuilder
from sitl_bridge.autopilot.modes import FlightMode
from sitl_bridge.mavlink.dialects import ARDUPILOT
from sitl_bridge.mavlink.framing import FrameDecoder
from sitl_bridge.sitl.fleet import Fleet, FleetConfig
from sitl_bridge.sitl.personalities import personality_named

GUIDED, LOITER, RTL, LAND, STABILIZE, BRAKE = (ARDUPILOT.custom_mode(m)
                                               for m in ("GUIDED", "LOITER", "RTL", "LAND", "STABILIZE", "BRAKE"))
VELOCITY_MASK = 3527
FAILED, ACCEPTED = mavlink.MAV_RESULT_FAILED, mavlink.MAV_RESULT_ACCEPTED


class Copter:
    """One simulated ArduCopter driven tick by tick through its real handler and decoder."""

    def __init__(self, ready_after_s: float = 1.0) -> None:
        self.fleet = Fleet(FleetConfig(load_scenario("paper"), 1, ready_after_s=ready_after_s, autopilot="ardupilot"))
        self.ap = self.fleet.autopilots[0]
        p = personality_named("ardupilot")
        self.schedule = p.schedule()
        self.builder = MessageBuilder(self.ap, 0, self.fleet.origin)
        self.handler = p.handler(self.ap, self.schedule, self.builder, self.fleet.origin)
        self.client = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        self.decoder = FrameDecoder()
        self.now_s, self.dt_s = 0.0, 0.01

    def send(self, msg: mavlink.MAVLink_message) -> list[mavlink.MAVLink_message]:
        for decoded in self.decoder.decode(msg.pack(self.client)):
            self.handler.handle(decoded, self.now_s)
        out = list(self.handler.outbox)
        self.handler.outbox.clear()
        return out

    def command(self, command: int, *params: float) -> int:
        p = [*params, *([0.0] * (7 - len(params)))]
        acks = [m for m in self.send(mavlink.MAVLink_command_long_message(1, 1, command, 0, *p))
                if m.get_type() == "COMMAND_ACK"]
        assert len(acks) == 1
        return acks[0].result

    def set_mode(self, custom_mode: int) -> int:
        return self.command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom_mode)

    def mode(self) -> int:
        return self.builder.heartbeat(None, self.now_s).custom_mode  # type: ignore[arg-type]

    def velocity(self, vn: float, ve: float, vd: float) -> None:
        self.send(mavlink.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, mavlink.MAV_FRAME_LOCAL_NED, VELOCITY_MASK, 0, 0, 0, vn, ve, vd, 0, 0, 0, 0, 0))

    def run(self, seconds: float, every=None) -> None:  # type: ignore[no-untyped-def]
        end = self.now_s + seconds
        while self.now_s < end:
            if every is not None:
                every()
            self.fleet.step(self.now_s, self.dt_s)
            self.now_s += self.dt_s

    def run_until(self, predicate, timeout_s: float) -> None:  # type: ignore[no-untyped-def]
        end = self.now_s + timeout_s
        while not predicate():
            assert self.now_s < end, "condition not reached in simulated time"
            self.run(self.dt_s)

    def texts(self) -> list[str]:
        return self.ap.state.texts

    def fly_guided(self, alt_m: float = 10.0) -> None:
        self.run(1.5)
        assert self.set_mode(GUIDED) == ACCEPTED
        assert self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
        assert self.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, alt_m) == ACCEPTED
        self.run_until(lambda: -self.fleet.batch.pos_ned_m[0, 2] > alt_m - 0.3, 30.0)


def test_heartbeat_is_an_arducopter_in_stabilize_and_modes_are_copter_numbers():
    c = Copter()
    hb = c.builder.heartbeat(None, 2.0)  # type: ignore[arg-type]
    assert (hb.autopilot, hb.type, hb.custom_mode) == (mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, mavlink.MAV_TYPE_QUADROTOR,
                                                       STABILIZE)
    c.run(1.5)
    for number in (LOITER, BRAKE, GUIDED, STABILIZE):
        assert c.set_mode(number) == ACCEPTED
        assert c.mode() == number
    assert c.set_mode(ARDUPILOT.custom_mode("ACRO")) == FAILED  # not flown here
    assert c.set_mode(99) == FAILED and "Mode change to 99 failed: unknown mode" in c.texts()
    assert c.set_mode(ARDUPILOT.custom_mode("AUTO")) == FAILED  # no mission
    assert c.mode() == STABILIZE
    c.send(mavlink.MAVLink_set_mode_message(1, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, LOITER))
    assert c.mode() == LOITER


def test_arming_needs_an_armable_mode_and_the_prearm_checks_unless_arming_check_is_0():
    c = Copter(ready_after_s=5.0)
    arm = mavlink.MAV_CMD_COMPONENT_ARM_DISARM
    assert c.command(arm, 1) == FAILED and c.texts()[-1] == "PreArm: Need 3D Fix"
    c.ap.params.set("ARMING_CHECK", 0)
    assert c.command(arm, 1) == ACCEPTED  # checks off: arms before the GPS is ready
    assert c.command(arm, 0) == ACCEPTED
    c.ap.params.set("ARMING_CHECK", 1)
    c.run(5.5)
    assert c.set_mode(RTL) == ACCEPTED
    assert c.command(arm, 1) == FAILED and c.texts()[-1] == "Arm: Mode not armable"
    assert c.set_mode(LOITER) == ACCEPTED and c.command(arm, 1) == ACCEPTED


def test_takeoff_only_armed_on_the_ground_in_guided_to_param7_above_home_and_stays_guided():
    c = Copter()
    c.run(1.5)
    takeoff = mavlink.MAV_CMD_NAV_TAKEOFF
    assert c.command(takeoff, 0, 0, 0, 0, 0, 0, 10) == FAILED  # disarmed
    assert c.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
    assert c.command(takeoff, 0, 0, 0, 0, 0, 0, 10) == FAILED  # STABILIZE has no user takeoff
    assert c.set_mode(GUIDED) == ACCEPTED
    assert c.command(takeoff, 0, 0, 0, 0, 0, 0, -3) == FAILED  # not above the vehicle
    assert c.command(takeoff, 0, 0, 0, 0, 0, 0, math.nan) == FAILED
    assert c.command(takeoff, 0, 0, 0, 0, 0, 0, 7.5) == ACCEPTED
    c.run(1.0)
    assert c.ap.landed_state() == mavlink.MAV_LANDED_STATE_TAKEOFF
    c.run(10.0)
    assert -c.fleet.batch.pos_ned_m[0, 2] == pytest.approx(7.5, abs=0.3)
    assert c.mode() == GUIDED and c.ap.landed_state() == mavlink.MAV_LANDED_STATE_IN_AIR
    assert c.command(takeoff, 0, 0, 0, 0, 0, 0, 15) == FAILED  # already flying


def test_guided_velocity_stops_after_guid_timeout_and_stays_guided():
    c = Copter()
    c.fly_guided()
    c.run(2.0, every=lambda: c.velocity(3.0, 0.0, 0.0))
    assert c.fleet.batch.vel_ned_m_s[0, 0] == pytest.approx(3.0, abs=0.2)
    c.run(2.5)  # GUID_TIMEOUT is 3 s: still obeyed
    assert c.fleet.batch.vel_ned_m_s[0, 0] == pytest.approx(3.0, abs=0.2)
    c.run(3.0)
    assert abs(c.fleet.batch.vel_ned_m_s[0, 0]) < 0.2 and c.mode() == GUIDED
    assert not any("Failsafe" in t for t in c.texts())


def test_setpoints_outside_guided_are_ignored():
    c = Copter()
    c.fly_guided()
    assert c.set_mode(LOITER) == ACCEPTED
    c.run(1.0, every=lambda: c.velocity(3.0, 0.0, 0.0))
    assert abs(c.fleet.batch.vel_ned_m_s[0, 0]) < 0.3
    assert c.handler.ignored["not_guided"] > 0


def test_parameters_have_arducopter_names_float_encoding_and_drive_the_flight():
    c = Copter()
    values = c.send(mavlink.MAVLink_param_request_list_message(1, 1))
    names = [v.param_id for v in values]
    for param in ARDUPILOT.params.values():
        assert param.name in names
    assert "MIS_TAKEOFF_ALT" not in names and "GF_ACTION" not in names
    disarm = next(v for v in values if v.param_id == "DISARM_DELAY")
    assert (disarm.param_type, disarm.param_value) == (mavlink.MAV_PARAM_TYPE_INT8, 10.0)  # a float, not bytewise
    reply = c.send(mavlink.MAVLink_param_set_message(1, 1, b"RTL_ALT", 2000.0, mavlink.MAV_PARAM_TYPE_INT32))
    assert reply[0].param_value == 2000.0 and c.ap.params["RTL_RETURN_ALT"] == 20.0
    reply = c.send(mavlink.MAVLink_param_set_message(1, 1, b"WPNAV_SPEED", 500.0, mavlink.MAV_PARAM_TYPE_REAL32))
    assert c.ap.params["MPC_XY_VEL_MAX"] == 5.0
    bytewise = struct.unpack("<f", struct.pack("<i", 3))[0]  # PX4's packing of 3 reads as ~4e-45, i.e. 0
    c.send(mavlink.MAVLink_param_set_message(1, 1, b"FENCE_ACTION", bytewise, mavlink.MAV_PARAM_TYPE_INT8))
    assert c.ap.params.raw("FENCE_ACTION") == 0  # type: ignore[attr-defined]
    c.send(mavlink.MAVLink_param_set_message(1, 1, b"FENCE_ACTION", 1.0, mavlink.MAV_PARAM_TYPE_INT8))
    assert c.ap.params.raw("FENCE_ACTION") == 1 and c.ap.params.refused == 0  # type: ignore[attr-defined]
    c.send(mavlink.MAVLink_param_set_message(1, 1, b"FENCE_ACTION", 9.0, mavlink.MAV_PARAM_TYPE_INT8))
    assert c.ap.params.refused == 1 and c.ap.params.raw("FENCE_ACTION") == 1  # type: ignore[attr-defined]


def test_only_heartbeat_streams_until_request_data_stream_asks():
    c = Copter()
    assert c.schedule.due(0.0) == [mavlink.MAVLINK_MSG_ID_HEARTBEAT]
    c.send(mavlink.MAVLink_request_data_stream_message(1, 1, mavlink.MAV_DATA_STREAM_POSITION, 10, 1))
    assert c.schedule.interval_us(mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT) == 100_000
    assert c.schedule.interval_us(mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED) == 100_000
    assert c.schedule.interval_us(mavlink.MAVLINK_MSG_ID_ATTITUDE) == -1
    c.send(mavlink.MAVLink_request_data_stream_message(1, 1, mavlink.MAV_DATA_STREAM_ALL, 4, 1))
    assert c.schedule.interval_us(mavlink.MAVLINK_MSG_ID_ATTITUDE) == 250_000
    c.send(mavlink.MAVLink_request_data_stream_message(1, 1, mavlink.MAV_DATA_STREAM_POSITION, 4, 0))
    assert c.schedule.interval_us(mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT) == -1
    assert c.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 200_000) \
        == ACCEPTED


def test_fence_action_applies_only_with_fence_enable():
    c = Copter()
    c.ap.params.set("FENCE_RADIUS", 30.0)
    c.fly_guided()
    c.run(14.0, every=lambda: c.velocity(3.0, 0.0, 0.0))
    assert c.mode() == GUIDED  # FENCE_ENABLE 0: no fence
    c.ap.params.set("FENCE_ENABLE", 1)
    c.run(0.5, every=lambda: c.velocity(3.0, 0.0, 0.0))
    assert c.mode() == RTL and "Fence breached: max horizontal distance" in c.texts()


def test_gcs_failsafe_rtls_after_fs_gcs_timeout_once_a_gcs_was_heard():
    c = Copter()
    c.ap.params.set("FS_GCS_ENABLE", 1)
    c.fly_guided()
    c.run(6.0)
    assert c.mode() == GUIDED  # no GCS heard yet: no failsafe
    gcs = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)
    c.run(3.0, every=lambda: c.send(gcs))
    c.run(4.5)
    assert c.mode() == GUIDED
    c.run(1.0)
    assert c.mode() == RTL and "GCS Failsafe" in c.texts()


def test_the_param_table_names_every_spec_once():
    specs = arducopter_specs(3, 30.0)
    table = ArduCopterParamTable(specs)
    assert len({s.name for s in specs}) == len(specs) == len(table)
    assert table.raw("SYSID_THISMAV") == 3 and table.raw("RTL_ALT") == 1500
    assert personality_named("ardupilot").autopilot(c := Copter().ap.config, table).state.mode == FlightMode.MANUAL
    assert c.dialect is ARDUPILOT
