"""ArduCopter's parameters for the simulated ArduCopter personality: ArduPilot names, units
and defaults on the wire, and the SI quantities the shared flight logic reads.

Names, units and defaults as ArduCopter 4.5 has them:

- ``ArduCopter/Parameters.cpp``: SYSID_THISMAV, PILOT_TKOFF_ALT (cm), RTL_ALT (cm),
  RTL_ALT_FINAL (cm), LAND_SPEED (cm/s), LAND_ALT_LOW (cm), DISARM_DELAY (s), FS_GCS_ENABLE,
  FS_GCS_TIMEOUT (s), GUID_TIMEOUT (s, ``ParametersG2::guided_timeout``).
- ``libraries/AC_WPNav/AC_WPNav.cpp``: WPNAV_SPEED, WPNAV_SPEED_UP, WPNAV_SPEED_DN (cm/s),
  WPNAV_ACCEL (cm/s/s).
- ``libraries/AC_Fence/AC_Fence.cpp``: FENCE_ENABLE, FENCE_TYPE (bitmask: 1 max altitude,
  2 circle, 4 polygon, 8 min altitude), FENCE_ACTION (0 report, 1 RTL or land, 2 land,
  3 SmartRTL or RTL or land, 4 brake or land, 5 SmartRTL or land), FENCE_ALT_MAX (m),
  FENCE_RADIUS (m), FENCE_MARGIN (m).
- ``libraries/AP_Arming/AP_Arming.cpp``: ARMING_CHECK (bitmask, 1 = all checks, 0 = none).

On the wire a value travels as a float whatever its type (``GCS_MAVLINK::send_parameter_value``
sends ``AP_Param::cast_to_float``), not bytewise as PX4 packs integers; AUTOPILOT_VERSION says
MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT accordingly.

The flight logic (:mod:`.flight_logic`) reads a few PX4-named SI quantities (MPC_XY_VEL_MAX,
RTL_RETURN_ALT, GF_ACTION, ...). :meth:`ArduCopterParamTable.__getitem__` answers those from
the ArduPilot values (:data:`SI_VIEW`), so one flight logic flies both personalities.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from pymavlink.dialects.v20 import common as mavlink

from sitl_bridge.autopilot.params import ParamSpec, ParamTable

REAL32 = mavlink.MAV_PARAM_TYPE_REAL32
INT8 = mavlink.MAV_PARAM_TYPE_INT8
INT16 = mavlink.MAV_PARAM_TYPE_INT16
INT32 = mavlink.MAV_PARAM_TYPE_INT32
_INTEGER_TYPES = frozenset({INT8, INT16, INT32})

#: FENCE_TYPE bits (``AC_FENCE_TYPE_*``).
FENCE_TYPE_ALT_MAX, FENCE_TYPE_CIRCLE, FENCE_TYPE_POLYGON = 1, 2, 4
#: FENCE_ACTION -> PX4 GF_ACTION doing the same here (SmartRTL is flown as RTL, BRAKE as Hold).
FENCE_ACTION_TO_GF_ACTION = {0: 1, 1: 3, 2: 5, 3: 3, 4: 2, 5: 3}


def arducopter_specs(sysid: int, fence_max_alt_m: float) -> tuple[ParamSpec, ...]:
    """The parameter set of ArduCopter vehicle ``sysid``; ``fence_max_alt_m`` (the scenario's
    height) bounds the default RTL_ALT (ArduCopter's 15 m, lowered to 2 m under the ceiling)."""
    rtl_alt_cm = round(100 * max(2.0, min(15.0, fence_max_alt_m - 2.0)))
    return (
        ParamSpec("SYSID_THISMAV", INT16, sysid, 1, 255, "this vehicle's MAVLink system id (read-only here)"),
        ParamSpec("ARMING_CHECK", INT32, 1, 0, 0x7FFFFFFF, "pre-arm checks bitmask: 1 all, 0 none"),
        ParamSpec("DISARM_DELAY", INT8, 10, 0, 127, "disarm this long after arming on the ground, s (0 off)"),
        ParamSpec("PILOT_TKOFF_ALT", REAL32, 0.0, 0.0, 1000.0, "pilot takeoff altitude, cm"),
        ParamSpec("GUID_TIMEOUT", REAL32, 3.0, 0.1, 5.0, "GUIDED velocity setpoint timeout, s"),
        ParamSpec("WPNAV_SPEED", REAL32, 1000.0, 20.0, 2000.0, "horizontal speed, cm/s"),
        ParamSpec("WPNAV_SPEED_UP", REAL32, 250.0, 10.0, 1000.0, "climb speed, cm/s"),
        ParamSpec("WPNAV_SPEED_DN", REAL32, 150.0, 10.0, 500.0, "descent speed, cm/s"),
        ParamSpec("WPNAV_ACCEL", REAL32, 250.0, 50.0, 500.0, "horizontal acceleration, cm/s/s"),
        ParamSpec("LAND_SPEED", INT16, 50, 30, 200, "final landing descent speed, cm/s"),
        ParamSpec("LAND_ALT_LOW", INT16, 1000, 100, 10000, "below this height land at LAND_SPEED, cm"),
        ParamSpec("RTL_ALT", INT32, rtl_alt_cm, 200, 300000, "return altitude above home, cm"),
        ParamSpec("RTL_ALT_FINAL", INT16, 0, 0, 1000, "final RTL altitude, cm (0: land)"),
        ParamSpec("FENCE_ENABLE", INT8, 0, 0, 1, "geofence on"),
        ParamSpec("FENCE_TYPE", INT8, FENCE_TYPE_ALT_MAX | FENCE_TYPE_CIRCLE | FENCE_TYPE_POLYGON, 0, 15,
                  "fence types bitmask: 1 max alt, 2 circle, 4 polygon, 8 min alt"),
        ParamSpec("FENCE_ACTION", INT8, 1, 0, 5, "breach action: 0 report 1 RTL/land 2 land 3 SmartRTL 4 brake"
                  " 5 SRTL/land"),
        ParamSpec("FENCE_ALT_MAX", REAL32, 100.0, 10.0, 1000.0, "fence maximum altitude above home, m"),
        ParamSpec("FENCE_RADIUS", REAL32, 300.0, 30.0, 10000.0, "circular fence radius around home, m"),
        ParamSpec("FENCE_MARGIN", REAL32, 2.0, 1.0, 10.0, "fence margin, m"),
        ParamSpec("FS_GCS_ENABLE", INT8, 0, 0, 7, "GCS failsafe: 0 off 1 RTL 2 RTL/continue 3 SmartRTL 4 SRTL/land "
                  "5 land 6 DO_LAND_START/RTL 7 brake/land"),
        ParamSpec("FS_GCS_TIMEOUT", REAL32, 5.0, 2.0, 120.0, "GCS heartbeat loss timeout, s"),
    )


def _fence_on(p: ArduCopterParamTable, bit: int) -> bool:
    return p.raw("FENCE_ENABLE") >= 1 and int(p.raw("FENCE_TYPE")) & bit != 0


#: PX4-named SI quantity the flight logic reads -> how it follows from ArduCopter's parameters.
SI_VIEW: dict[str, Callable[[ArduCopterParamTable], float]] = {
    "MPC_XY_VEL_MAX": lambda p: p.raw("WPNAV_SPEED") / 100.0,
    "MPC_Z_VEL_MAX_UP": lambda p: p.raw("WPNAV_SPEED_UP") / 100.0,
    "MPC_Z_VEL_MAX_DN": lambda p: p.raw("WPNAV_SPEED_DN") / 100.0,
    "MPC_ACC_HOR": lambda p: p.raw("WPNAV_ACCEL") / 100.0,
    "MPC_TKO_SPEED": lambda p: p.raw("WPNAV_SPEED_UP") / 100.0,
    "MPC_LAND_SPEED": lambda p: p.raw("LAND_SPEED") / 100.0,
    "MPC_LAND_ALT2": lambda p: p.raw("LAND_ALT_LOW") / 100.0,
    "RTL_RETURN_ALT": lambda p: p.raw("RTL_ALT") / 100.0,
    "MIS_TAKEOFF_ALT": lambda p: p.raw("PILOT_TKOFF_ALT") / 100.0,
    "COM_OF_LOSS_T": lambda p: p.raw("GUID_TIMEOUT"),
    # ModeLand / ModeRTL disarm as soon as the landing detector fires; DISARM_DELAY after arming.
    "COM_DISARM_LAND": lambda p: 0.0,
    "COM_DISARM_PRFLT": lambda p: p.raw("DISARM_DELAY"),
    "GF_ACTION": lambda p: float(FENCE_ACTION_TO_GF_ACTION[int(p.raw("FENCE_ACTION"))])
    if p.raw("FENCE_ENABLE") >= 1 else 0.0,
    "GF_MAX_HOR_DIST": lambda p: p.raw("FENCE_RADIUS") if _fence_on(p, FENCE_TYPE_CIRCLE) else 0.0,
    "GF_MAX_VER_DIST": lambda p: p.raw("FENCE_ALT_MAX") if _fence_on(p, FENCE_TYPE_ALT_MAX) else 0.0,
}


class ArduCopterParamTable(ParamTable):
    """ArduCopter's parameters: float encoding on the wire, and the SI view of :data:`SI_VIEW`."""

    def __init__(self, specs: tuple[ParamSpec, ...]) -> None:
        super().__init__(specs)
        self.read_only = frozenset({"SYSID_THISMAV"})

    def raw(self, name: str) -> float:
        """The ArduPilot parameter ``name`` in its own unit."""
        return super().__getitem__(name)

    def __getitem__(self, name: str) -> float:
        view = SI_VIEW.get(name)
        return view(self) if view is not None else self.raw(name)

    def value_message(self, index: int) -> mavlink.MAVLink_param_value_message:
        """PARAM_VALUE with the value cast to float, as ArduPilot sends every type."""
        name = list(self)[index]
        spec = self.spec(name)
        return mavlink.MAVLink_param_value_message(name.encode(), self.raw(name), spec.param_type, len(self), index)

    @staticmethod
    def _decode(spec: ParamSpec, wire_value: float, wire_type: int) -> float | None:
        """ArduPilot reads PARAM_SET's float as the value (``AP_Param::set_float``); an integer
        parameter takes the value rounded (an out-of-range one is refused by the caller)."""
        if not math.isfinite(wire_value):
            return None
        return float(round(wire_value)) if spec.param_type in _INTEGER_TYPES else float(wire_value)
