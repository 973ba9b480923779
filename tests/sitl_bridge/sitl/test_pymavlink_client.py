"""A real pymavlink ``mavutil`` client over loopback UDP: heartbeat, parameters, arming,
mode changes, offboard loss, and commands addressed to other systems."""

import math
import struct

import pytest
from pymavlink.dialects.v20 import common as mavlink

from tests.harness.sitl_harness import PX4_HOLD, PX4_LAND, PX4_OFFBOARD, PX4_RTL, MavClient, running_sitl

pytestmark = pytest.mark.network

ARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM
OK = mavlink.MAV_RESULT_ACCEPTED


def test_wait_heartbeat_sees_a_px4_quadrotor(client):
    with running_sitl([client.port]):
        hb = client.conn.wait_heartbeat(timeout=10)
        assert hb is not None
        assert (hb.type, hb.autopilot) == (mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4)
        assert client.conn.target_system == 1 and hb.get_srcComponent() == 1
        assert hb.custom_mode == PX4_HOLD
        assert client.conn.flightmode == "LOITER"


def test_parameters_read_list_and_set(client):
    with running_sitl([client.port]):
        client.conn.wait_heartbeat(timeout=10)
        client.conn.param_fetch_one("MIS_TAKEOFF_ALT")
        value = client.wait_type("PARAM_VALUE", lambda m: m.param_id == "MIS_TAKEOFF_ALT")
        assert value.param_value == pytest.approx(2.5) and value.param_type == mavlink.MAV_PARAM_TYPE_REAL32
        client.conn.param_set_send("MIS_TAKEOFF_ALT", 7.5, mavlink.MAV_PARAM_TYPE_REAL32)
        echoed = client.wait_type("PARAM_VALUE", lambda m: m.param_id == "MIS_TAKEOFF_ALT")
        assert echoed.param_value == pytest.approx(7.5)
        gf_bytewise = struct.unpack("<f", struct.pack("<i", 3))[0]
        client.conn.param_set_send("GF_ACTION", gf_bytewise, mavlink.MAV_PARAM_TYPE_INT32)
        gf = client.wait_type("PARAM_VALUE", lambda m: m.param_id == "GF_ACTION")
        assert struct.unpack("<i", struct.pack("<f", gf.param_value))[0] == 3
        client.conn.param_set_send("COM_OF_LOSS_T", math.nan, mavlink.MAV_PARAM_TYPE_REAL32)
        kept = client.wait_type("PARAM_VALUE", lambda m: m.param_id == "COM_OF_LOSS_T")
        assert kept.param_value == pytest.approx(1.0)  # refused, unchanged
        client.conn.param_fetch_all()
        seen = {}
        client.wait(lambda m: m.get_type() == "PARAM_VALUE" and bool(seen.setdefault(m.param_index, m))
                    and len(seen) == m.param_count)
        names = {m.param_id for m in seen.values()}
        assert {"MIS_TAKEOFF_ALT", "COM_OF_LOSS_T", "MPC_XY_VEL_MAX", "GF_MAX_HOR_DIST"} <= names


def test_arm_mode_changes_takeoff_offboard_loss_and_land(client):
    with running_sitl([client.port], speed=4.0, ready_after_s=2.0) as server:
        conn = client.conn
        conn.wait_heartbeat(timeout=10)
        if server.sim_time_s < 1.5:
            assert client.command(ARM, 1) == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
        client.wait_type("SYS_STATUS", lambda m: m.onboard_control_sensors_health
                         & mavlink.MAV_SYS_STATUS_PREARM_CHECK)
        assert client.command(ARM, 1) == OK
        client.wait_type("HEARTBEAT", lambda m: m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        assert conn.motors_armed()
        conn.set_mode("OFFBOARD")  # no setpoints yet
        assert client.wait_type("COMMAND_ACK").result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
        assert client.command(mavlink.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 7)) == OK
        client.wait_type("GLOBAL_POSITION_INT", lambda m: m.relative_alt > 2000)
        client.wait_type("HEARTBEAT", lambda m: m.custom_mode == PX4_HOLD)
        client.velocity(2.0, 0.0, 0.0)
        conn.set_mode("OFFBOARD")
        assert client.wait_type("COMMAND_ACK", every=lambda: client.velocity(2.0, 0.0, 0.0)).result == OK
        client.wait_type("HEARTBEAT", lambda m: m.custom_mode == PX4_OFFBOARD,
                         every=lambda: client.velocity(2.0, 0.0, 0.0))
        client.wait_type("LOCAL_POSITION_NED", lambda m: m.vx > 1.9, every=lambda: client.velocity(2.0, 0.0, 0.0))
        # setpoints stop: Hold within 1.5 simulated seconds, then it stops moving
        stopped_ms = client.last["LOCAL_POSITION_NED"].time_boot_ms
        client.wait_type("HEARTBEAT", lambda m: m.custom_mode == PX4_HOLD)
        hold_ms = client.wait_type("LOCAL_POSITION_NED").time_boot_ms
        assert (hold_ms - stopped_ms) / 1000.0 < 1.5
        client.wait_type("LOCAL_POSITION_NED", lambda m: math.hypot(m.vx, m.vy) < 0.05)
        conn.set_mode("RTL")
        client.wait_type("HEARTBEAT", lambda m: m.custom_mode == PX4_RTL)
        conn.set_mode("LAND")
        client.wait_type("HEARTBEAT", lambda m: m.custom_mode == PX4_LAND)
        client.wait_type("EXTENDED_SYS_STATE", lambda m: m.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND,
                         timeout_s=30)
        client.wait_type("HEARTBEAT", lambda m: not m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)


def test_commands_to_another_sysid_are_ignored(client):
    with running_sitl([client.port]) as server:
        client.conn.wait_heartbeat(timeout=10)
        client.wait_type("SYS_STATUS", lambda m: m.onboard_control_sensors_health
                         & mavlink.MAV_SYS_STATUS_PREARM_CHECK)
        client.conn.mav.command_long_send(2, 1, ARM, 0, 1, 0, 0, 0, 0, 0, 0)
        with pytest.raises(AssertionError, match="no matching message"):
            client.wait_type("COMMAND_ACK", timeout_s=1.0)
        assert not client.last["HEARTBEAT"].base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        assert server.vehicles[0].handler.ignored["other_system"] >= 1
        assert client.command(ARM, 1) == OK  # the same command to sysid 1 works


def test_gcs_link_gets_the_same_vehicle(client):
    gcs = MavClient()
    try:
        with running_sitl([client.port], gcs=("127.0.0.1", gcs.port), gcs_bind_base_port=0):
            hb = gcs.conn.wait_heartbeat(timeout=10)
            assert hb.get_srcSystem() == 1 and hb.autopilot == mavlink.MAV_AUTOPILOT_PX4
            gcs.wait_type("SYS_STATUS", lambda m: m.onboard_control_sensors_health
                          & mavlink.MAV_SYS_STATUS_PREARM_CHECK)
            assert gcs.command(ARM, 1) == OK  # commands work from the ground station link too
            client.wait_type("HEARTBEAT", lambda m: m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
    finally:
        gcs.close()
