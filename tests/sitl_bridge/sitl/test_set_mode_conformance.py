"""MAV_CMD_DO_SET_MODE and the SET_MODE message over real UDP with pymavlink, against both
personalities, answered as PX4's Commander (``Commander::handle_command``) and ArduPilot's
``GCS_MAVLINK::_set_mode_common`` answer them (sitl_bridge/autopilot/set_mode.py cites both):
param1's MAV_MODE_FLAG_CUSTOM_MODE_ENABLED decides whether params 2-3 name the mode."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sitl_bridge.mavlink.dialects import ARDUPILOT
from tests.harness.sitl_harness import PX4_HOLD, PX4_TAKEOFF, MavClient, running_sitl

pytestmark = pytest.mark.network

SET_MODE = mavlink.MAV_CMD_DO_SET_MODE
ARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM
CUSTOM = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
ACCEPTED, DENIED, FAILED = mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_DENIED, mavlink.MAV_RESULT_FAILED
REJECTED, UNSUPPORTED = mavlink.MAV_RESULT_TEMPORARILY_REJECTED, mavlink.MAV_RESULT_UNSUPPORTED
PX4_AUTO, PX4_TAKEOFF_SUB, PX4_OFFBOARD_MAIN = 4, 2, 6


def _mode(client: MavClient) -> int:
    return client.wait_type("HEARTBEAT", lambda m: m.get_srcSystem() == 1).custom_mode


def _saw_text(client: MavClient, prefix: str) -> None:
    """A STATUSTEXT starting with ``prefix`` came (perhaps read already while waiting for an ack)."""
    if not any(text.startswith(prefix) for text in client.texts):
        client.wait_type("STATUSTEXT", lambda m: m.text.startswith(prefix), timeout_s=5)


def _set_mode_message_ack(client: MavClient, base_mode: int, custom_mode: int, acked_command: int) -> int:
    client.conn.mav.set_mode_send(1, base_mode, custom_mode)
    return client.wait_type("COMMAND_ACK", lambda m: m.command == acked_command).result


def test_px4_reads_params_2_3_only_with_the_custom_mode_flag(client) -> None:
    with running_sitl([client.port]):
        client.conn.wait_heartbeat(timeout=10)
        client.wait_type("HEARTBEAT", lambda m: m.system_status == mavlink.MAV_STATE_STANDBY, timeout_s=20)
        assert client.command(ARM, 1) == ACCEPTED
        # no flag, no base-mode flag that chooses a mode: Commander changes nothing and says ACCEPTED
        assert client.command(SET_MODE, 0, PX4_AUTO, PX4_TAKEOFF_SUB) == ACCEPTED
        assert client.command(SET_MODE, mavlink.MAV_MODE_FLAG_SAFETY_ARMED, PX4_AUTO, PX4_TAKEOFF_SUB) == ACCEPTED
        assert _mode(client) == PX4_HOLD, "params 2-3 without the flag must not change the mode"
        # the same params with the flag: AUTO.TAKEOFF
        assert client.command(SET_MODE, CUSTOM, PX4_AUTO, PX4_TAKEOFF_SUB) == ACCEPTED
        client.wait_type("HEARTBEAT", lambda m: m.custom_mode == PX4_TAKEOFF, timeout_s=5)


def test_px4_base_mode_flags_and_unknown_numbers_are_answered_as_commander_does(client) -> None:
    with running_sitl([client.port]):
        client.conn.wait_heartbeat(timeout=10)
        # base mode alone: AUTO_ENABLED asks for Mission (refused here: no mission uploaded) ...
        assert client.command(SET_MODE, mavlink.MAV_MODE_FLAG_AUTO_ENABLED) == REJECTED
        # ... MANUAL_INPUT with GUIDED asks for Position (no sticks: refused), without either Manual (not flown)
        guided = mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
        assert client.command(SET_MODE, guided) == REJECTED
        assert client.command(SET_MODE, mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED) == UNSUPPORTED
        # a main mode Commander does not know: no navigation state, ACCEPTED, nothing changes
        assert client.command(SET_MODE, CUSTOM, 99, 0) == ACCEPTED
        # an AUTO sub mode outside Commander's switch (VTOL_TAKEOFF, 10)
        assert client.command(SET_MODE, CUSTOM, PX4_AUTO, 10) == REJECTED
        _saw_text(client, "Unsupported auto mode")
        assert client.command(SET_MODE, CUSTOM, float("nan"), 0) == DENIED
        assert _mode(client) == PX4_HOLD


def test_px4_set_mode_message_is_the_same_command_and_acknowledged_as_176(client) -> None:
    with running_sitl([client.port]):
        client.conn.wait_heartbeat(timeout=10)
        offboard = PX4_OFFBOARD_MAIN << 16
        # without the flag the custom mode is not read: ACCEPTED, still Hold
        assert _set_mode_message_ack(client, 0, offboard, SET_MODE) == ACCEPTED
        assert _mode(client) == PX4_HOLD
        # with it: Offboard, refused without a setpoint stream as PX4 refuses it
        assert _set_mode_message_ack(client, CUSTOM, offboard, SET_MODE) == REJECTED
        assert _set_mode_message_ack(client, CUSTOM, PX4_HOLD, SET_MODE) == ACCEPTED


def test_arducopter_accepts_custom_modes_only(client) -> None:
    guided, loiter = ARDUPILOT.custom_mode("GUIDED"), ARDUPILOT.custom_mode("LOITER")
    with running_sitl([client.port], autopilot="ardupilot", ready_after_s=0.0):
        start = _mode(client)
        assert client.command(SET_MODE, 0, guided) == DENIED
        assert client.command(SET_MODE, mavlink.MAV_MODE_FLAG_GUIDED_ENABLED, guided) == DENIED
        assert _mode(client) == start != guided
        assert client.command(SET_MODE, CUSTOM, guided) == ACCEPTED
        client.wait_type("HEARTBEAT", lambda m: m.custom_mode == guided, timeout_s=5)
        assert client.command(SET_MODE, CUSTOM, 99) == FAILED
        _saw_text(client, "Mode change to 99 failed")
        # base mode exactly MAV_MODE_FLAG_DECODE_POSITION_SAFETY: the safety switch (off: ACCEPTED)
        safety = mavlink.MAV_MODE_FLAG_DECODE_POSITION_SAFETY
        assert client.command(SET_MODE, safety, 0) == ACCEPTED
        assert client.command(SET_MODE, safety, 2) == DENIED
        # SET_MODE: the same rule, acknowledged as command 11 (MAVLINK_MSG_ID_SET_MODE)
        assert _set_mode_message_ack(client, 0, loiter, mavlink.MAVLINK_MSG_ID_SET_MODE) == DENIED
        assert _mode(client) == guided
        assert _set_mode_message_ack(client, CUSTOM, loiter, mavlink.MAVLINK_MSG_ID_SET_MODE) == ACCEPTED
        client.wait_type("HEARTBEAT", lambda m: m.custom_mode == loiter, timeout_s=5)
        assert _set_mode_message_ack(client, CUSTOM, 99, mavlink.MAVLINK_MSG_ID_SET_MODE) == FAILED
