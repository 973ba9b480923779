"""The ArduCopter dialect: how the pymavlink link reads and commands an ArduPilot multicopter,
and the wire tables the simulated ArduCopter personality (:mod:`sitl_bridge.autopilot.arducopter`)
speaks.

- Modes: HEARTBEAT ``custom_mode`` is the mode number of ``Mode::Number``
  (``ArduCopter/mode.h``); velocity setpoints are obeyed in GUIDED.
- MAV_CMD_DO_SET_MODE: param1 base mode flags, param2 the mode number
  (``libraries/GCS_MAVLink/GCS_Common.cpp``, ``GCS_MAVLINK::handle_command_do_set_mode``).
- NAV_TAKEOFF param7 is metres above home (``ArduCopter/GCS_Mavlink.cpp``,
  ``GCS_MAVLINK_Copter::handle_command_long_packet``, into ``ModeGuided::do_user_takeoff_start``
  in ``ArduCopter/mode_guided.cpp``, which sets the target ``ABOVE_HOME``); GUIDED takes it.
- Telemetry streams are sent when asked (SET_MESSAGE_INTERVAL), not by default on a new link.
- Parameters (``ArduCopter/Parameters.cpp``, ``libraries/AC_Fence/AC_Fence.cpp``):
  PILOT_TKOFF_ALT and RTL_ALT in centimetres, FENCE_RADIUS and FENCE_ALT_MAX in metres,
  FENCE_ACTION (values unlike PX4's GF_ACTION), GUID_TIMEOUT in seconds.
- Legacy stream groups of REQUEST_DATA_STREAM (:data:`DATA_STREAM_MESSAGES`): which messages
  each MAV_DATA_STREAM_* id turns on, as the ``STREAM_*_msgs`` tables of
  ``ArduCopter/GCS_Mavlink.cpp`` list them (only the messages this simulator builds), handled by
  ``GCS_MAVLINK::handle_request_data_stream`` (``libraries/GCS_MAVLink/GCS_Common.cpp``).
"""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink

from sitl_bridge.mavlink.dialects.base import (
    AltitudeReference,
    Dialect,
    ModeRole,
    ParamName,
    ParamRole,
    as_uint,
)

#: ``Mode::Number`` of ArduCopter: name -> number.
MODES = {"STABILIZE": 0, "ACRO": 1, "ALT_HOLD": 2, "AUTO": 3, "GUIDED": 4, "LOITER": 5, "RTL": 6, "CIRCLE": 7,
         "LAND": 9, "DRIFT": 11, "SPORT": 13, "FLIP": 14, "AUTOTUNE": 15, "POSHOLD": 16, "BRAKE": 17, "THROW": 18,
         "AVOID_ADSB": 19, "GUIDED_NOGPS": 20, "SMART_RTL": 21, "FLOWHOLD": 22, "FOLLOW": 23, "ZIGZAG": 24,
         "SYSTEMID": 25, "AUTOROTATE": 26}

#: Streams the link needs, msgid -> Hz (ArduPilot sends them only when asked).
STREAM_RATES_HZ = {mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 50.0, mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 50.0,
                   mavlink.MAVLINK_MSG_ID_ATTITUDE: 50.0, mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 5.0,
                   mavlink.MAVLINK_MSG_ID_SYS_STATUS: 2.0}


_M = mavlink
#: MAV_DATA_STREAM_* -> the message ids of that group (``STREAM_*_msgs`` in ``ArduCopter/GCS_Mavlink.cpp``).
DATA_STREAM_MESSAGES: dict[int, tuple[int, ...]] = {
    _M.MAV_DATA_STREAM_EXTENDED_STATUS: (_M.MAVLINK_MSG_ID_SYS_STATUS, _M.MAVLINK_MSG_ID_GPS_RAW_INT),
    _M.MAV_DATA_STREAM_POSITION: (_M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, _M.MAVLINK_MSG_ID_LOCAL_POSITION_NED),
    _M.MAV_DATA_STREAM_EXTRA1: (_M.MAVLINK_MSG_ID_ATTITUDE,),
    _M.MAV_DATA_STREAM_EXTRA2: (_M.MAVLINK_MSG_ID_VFR_HUD,),
    _M.MAV_DATA_STREAM_EXTRA3: (_M.MAVLINK_MSG_ID_SYSTEM_TIME, _M.MAVLINK_MSG_ID_BATTERY_STATUS),
}


#: ArduCopter V4.5.7, official: FIRMWARE_VERSION major.minor.patch.type.
FLIGHT_SW_VERSION = (4 << 24) | (5 << 16) | (7 << 8) | 255
#: What ``GCS_MAVLINK::capabilities`` (``libraries/GCS_MAVLink/GCS_Common.cpp``) reports, of what is simulated.
CAPABILITIES = (mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED)


class NumberedModeCodec:
    """``custom_mode`` is the mode number; DO_SET_MODE carries it in param2 (param3 unused)."""

    def canonical(self, custom_mode: int) -> int:
        return custom_mode

    def set_mode_params(self, custom_mode: int, armed: bool) -> tuple[float, float, float]:
        return float(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(custom_mode), 0.0

    def from_set_mode_params(self, param2: float, param3: float) -> int | None:
        return as_uint(param2, 32)


ARDUPILOT = Dialect(
    name="ardupilot",
    autopilot=mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
    vehicle_type=mavlink.MAV_TYPE_QUADROTOR,
    codec=NumberedModeCodec(),
    modes=MODES,
    roles={ModeRole.OFFBOARD: "GUIDED", ModeRole.HOLD: "LOITER", ModeRole.LAND: "LAND", ModeRole.RTL: "RTL",
           ModeRole.MISSION: "AUTO", ModeRole.POSITION: "POSHOLD", ModeRole.MANUAL: "STABILIZE",
           ModeRole.BRAKE: "BRAKE"},
    params={
        ParamRole.TAKEOFF_ALTITUDE: ParamName("PILOT_TKOFF_ALT", "cm", 0.01),
        ParamRole.RTL_ALTITUDE: ParamName("RTL_ALT", "cm", 0.01),
        ParamRole.GEOFENCE_ACTION: ParamName("FENCE_ACTION", "enum"),
        ParamRole.GEOFENCE_MAX_HORIZONTAL: ParamName("FENCE_RADIUS", "m"),
        ParamRole.GEOFENCE_MAX_ALTITUDE: ParamName("FENCE_ALT_MAX", "m"),
        ParamRole.OFFBOARD_LOSS_TIMEOUT: ParamName("GUID_TIMEOUT", "s"),
    },
    takeoff_altitude=AltitudeReference.HOME,
    land_by_command=False,
    arm_in_mode="GUIDED",
    stream_rates_hz=STREAM_RATES_HZ,
    capabilities=CAPABILITIES,
    flight_sw_version=FLIGHT_SW_VERSION,
)
