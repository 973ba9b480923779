"""The PX4 dialect: the table the simulated autopilot speaks and PX4 vehicles are read with.

- Modes (``src/modules/commander/px4_custom_mode.h``, ``union px4_custom_mode``): HEARTBEAT
  ``custom_mode`` packs ``main_mode`` in bits 16-23 and ``sub_mode`` in bits 24-31 (bits 0-15
  reserved); a sub mode is meaningful under AUTO only (PX4_CUSTOM_MAIN_MODE_AUTO = 4). The names
  are MAVSDK's ``FlightMode`` names, so both link backends report the same words.
- MAV_CMD_DO_SET_MODE: param1 base mode flags, param2 main mode, param3 sub mode, each read as
  ``uint8_t`` (``src/modules/commander/Commander.cpp``, ``Commander::handle_command``, case
  ``VEHICLE_CMD_DO_SET_MODE``); SET_MODE's ``custom_mode`` is unpacked into the same command
  (``src/modules/mavlink/mavlink_receiver.cpp``, ``MavlinkReceiver::handle_message_set_mode``).
- NAV_TAKEOFF param7 is an AMSL altitude, NaN for MIS_TAKEOFF_ALT above home
  (``src/modules/navigator/navigator_main.cpp``, ``Navigator::run``, ``VEHICLE_CMD_NAV_TAKEOFF``).
- Parameters in metres and seconds (``src/modules/navigator/``: MIS_TAKEOFF_ALT in
  ``mission_params.c``, RTL_RETURN_ALT in ``rtl_params.c``, GF_ACTION, GF_MAX_HOR_DIST and
  GF_MAX_VER_DIST in ``geofence_params.c``; COM_OF_LOSS_T in
  ``src/modules/commander/commander_params.c``).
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

#: PX4_CUSTOM_MAIN_MODE_AUTO: the only main mode whose sub mode is read.
MAIN_MODE_AUTO = 4
#: PX4_CUSTOM_MAIN_MODE_* with the MAVSDK name of each (AUTO itself is named by its sub modes).
MAIN_MODES = {"MANUAL": 1, "ALTCTL": 2, "POSCTL": 3, "ACRO": 5, "OFFBOARD": 6, "STABILIZED": 7, "RATTITUDE": 8}
#: PX4_CUSTOM_SUB_MODE_AUTO_* (LOITER is MAVSDK's HOLD, RTL its RETURN_TO_LAUNCH, FOLLOW_TARGET its FOLLOW_ME).
AUTO_SUB_MODES = {"READY": 1, "TAKEOFF": 2, "HOLD": 3, "MISSION": 4, "RETURN_TO_LAUNCH": 5, "LAND": 6,
                  "FOLLOW_ME": 8}

#: PX4 v1.15.0, official release: FIRMWARE_VERSION major.minor.patch.type.
FLIGHT_SW_VERSION = (1 << 24) | (15 << 16) | (0 << 8) | 255
CAPABILITIES = (mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
                | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED)


def pack(main_mode: int, sub_mode: int = 0) -> int:
    """``custom_mode`` of a main and a sub mode (``union px4_custom_mode``)."""
    return (int(main_mode) << 16) | (int(sub_mode) << 24)


class Px4ModeCodec:
    """PX4's packing of modes into ``custom_mode`` and DO_SET_MODE params (module docstring)."""

    def canonical(self, custom_mode: int) -> int:
        main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
        return pack(main, sub if main == MAIN_MODE_AUTO else 0)

    def set_mode_params(self, custom_mode: int, armed: bool) -> tuple[float, float, float]:
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
        return float(base), float((custom_mode >> 16) & 0xFF), float((custom_mode >> 24) & 0xFF)

    def from_set_mode_params(self, param2: float, param3: float) -> int | None:
        main, sub = as_uint(param2, 8), as_uint(param3, 8)
        if main is None or sub is None:
            return None
        return self.canonical(pack(main, sub))


MODES = {**{name: pack(main) for name, main in MAIN_MODES.items()},
         **{name: pack(MAIN_MODE_AUTO, sub) for name, sub in AUTO_SUB_MODES.items()}}

PX4 = Dialect(
    name="px4",
    autopilot=mavlink.MAV_AUTOPILOT_PX4,
    vehicle_type=mavlink.MAV_TYPE_QUADROTOR,
    codec=Px4ModeCodec(),
    modes=MODES,
    roles={ModeRole.OFFBOARD: "OFFBOARD", ModeRole.HOLD: "HOLD", ModeRole.LAND: "LAND",
           ModeRole.RTL: "RETURN_TO_LAUNCH", ModeRole.TAKEOFF: "TAKEOFF", ModeRole.MISSION: "MISSION",
           ModeRole.POSITION: "POSCTL"},
    params={
        ParamRole.TAKEOFF_ALTITUDE: ParamName("MIS_TAKEOFF_ALT", "m"),
        ParamRole.RTL_ALTITUDE: ParamName("RTL_RETURN_ALT", "m"),
        ParamRole.GEOFENCE_ACTION: ParamName("GF_ACTION", "enum"),
        ParamRole.GEOFENCE_MAX_HORIZONTAL: ParamName("GF_MAX_HOR_DIST", "m"),
        ParamRole.GEOFENCE_MAX_ALTITUDE: ParamName("GF_MAX_VER_DIST", "m"),
        ParamRole.OFFBOARD_LOSS_TIMEOUT: ParamName("COM_OF_LOSS_T", "s"),
    },
    takeoff_altitude=AltitudeReference.AMSL,
    land_by_command=True,
    stream_rates_hz={},
    capabilities=CAPABILITIES,
    flight_sw_version=FLIGHT_SW_VERSION,
)
