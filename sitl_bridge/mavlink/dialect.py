"""Autopilot personalities for the pymavlink backend: mode numbers and names, PX4 and ArduCopter.

Selected by the HEARTBEAT's ``autopilot`` field: 12 (MAV_AUTOPILOT_PX4) or 3
(MAV_AUTOPILOT_ARDUPILOTMEGA).

- PX4: ``custom_mode = (main_mode << 16) | (sub_mode << 24)`` (``px4_custom_mode.h``);
  DO_SET_MODE carries base flags, main mode and sub mode in params 1-3. Mode names are
  MAVSDK's ``FlightMode`` names, so both backends report the same words.
- ArduCopter: ``custom_mode`` is the mode number (GUIDED 4, LOITER 5, RTL 6, LAND 9, BRAKE
  17); DO_SET_MODE carries base flags and the number in params 1-2. Velocity setpoints are
  obeyed in GUIDED only; takeoff is NAV_TAKEOFF with the altitude (metres above home) in param 7.
"""

from __future__ import annotations

from dataclasses import dataclass

MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_PX4 = 12
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_SAFETY_ARMED = 128

_PX4_MAIN = {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 5: "ACRO", 6: "OFFBOARD", 7: "STABILIZED", 8: "RATTITUDE"}
_PX4_AUTO = {1: "READY", 2: "TAKEOFF", 3: "HOLD", 4: "MISSION", 5: "RETURN_TO_LAUNCH", 6: "LAND",
             8: "FOLLOW_ME"}
_PX4_MODES = {  # name -> (main, sub)
    "OFFBOARD": (6, 0), "HOLD": (4, 3), "RETURN_TO_LAUNCH": (4, 5), "LAND": (4, 6),
    "TAKEOFF": (4, 2), "POSCTL": (3, 0),
}

_ACM_MODES = {0: "STABILIZE", 1: "ACRO", 2: "ALT_HOLD", 3: "AUTO", 4: "GUIDED", 5: "LOITER", 6: "RTL",
              7: "CIRCLE", 9: "LAND", 11: "DRIFT", 13: "SPORT", 15: "AUTOTUNE", 16: "POSHOLD", 17: "BRAKE",
              18: "THROW", 20: "GUIDED_NOGPS", 21: "SMART_RTL"}


@dataclass(frozen=True)
class Personality:
    """What the link needs to know about one autopilot family."""

    name: str
    #: mode names for the link's roles
    offboard_mode: str
    hold_mode: str
    land_mode: str
    rtl_mode: str

    def mode_name(self, custom_mode: int) -> str:
        """The mode name for a HEARTBEAT ``custom_mode``; ``UNKNOWN(n)`` for others."""
        if self.name == "px4":
            main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
            if main == 4:
                return _PX4_AUTO.get(sub, f"UNKNOWN({custom_mode})")
            return _PX4_MAIN.get(main, f"UNKNOWN({custom_mode})")
        return _ACM_MODES.get(custom_mode, f"UNKNOWN({custom_mode})")

    def set_mode_params(self, mode: str, armed: bool) -> tuple[float, float, float]:
        """DO_SET_MODE params 1-3 that select ``mode``."""
        base = float(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (MAV_MODE_FLAG_SAFETY_ARMED if armed else 0))
        if self.name == "px4":
            main, sub = _PX4_MODES[mode]
            return base, float(main), float(sub)
        number = {name: num for num, name in _ACM_MODES.items()}[mode]
        return float(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(number), 0.0


PX4 = Personality(name="px4", offboard_mode="OFFBOARD", hold_mode="HOLD", land_mode="LAND",
                  rtl_mode="RETURN_TO_LAUNCH")
ARDUCOPTER = Personality(name="ardupilot", offboard_mode="GUIDED", hold_mode="LOITER", land_mode="LAND",
                         rtl_mode="RTL")


def personality_for(autopilot: int) -> Personality | None:
    """The personality for a HEARTBEAT ``autopilot`` value; None for a non-autopilot (GCS...)."""
    if autopilot == MAV_AUTOPILOT_PX4:
        return PX4
    if autopilot == MAV_AUTOPILOT_ARDUPILOTMEGA:
        return ARDUCOPTER
    return None
