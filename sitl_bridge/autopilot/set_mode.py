"""MAV_CMD_DO_SET_MODE (176) and the SET_MODE message (#11), answered as each firmware's source does.

PX4 (``src/modules/commander/Commander.cpp``, ``Commander::handle_command``, case
``VEHICLE_CMD_DO_SET_MODE``): param1 is the base mode, param2 the custom main mode, param3 the
sub mode, each cast to ``uint8_t``.

- With MAV_MODE_FLAG_CUSTOM_MODE_ENABLED in param1 the main/sub mode names the navigation state
  (MANUAL, ALTCTL, POSCTL, AUTO with sub mode LOITER, MISSION, RTL, TAKEOFF, LAND,
  FOLLOW_TARGET, PRECLAND or EXTERNAL1-8, and sub mode 0 meaning MISSION; ACRO, STABILIZED,
  OFFBOARD). An AUTO sub mode outside those is refused, TEMPORARILY_REJECTED, with "Unsupported
  auto mode"; a main mode outside those changes nothing and is ACCEPTED.
- Without the flag the base mode's own flags choose: AUTO_ENABLED -> MISSION; MANUAL_INPUT with
  GUIDED -> POSCTL, with STABILIZE -> STABILIZED, else MANUAL; none of them: nothing changes,
  ACCEPTED.
- A change the state machine refuses is TEMPORARILY_REJECTED (here: what
  :meth:`~sitl_bridge.autopilot.autopilot.Autopilot.set_mode` answers).

SET_MODE is turned into that same command (``src/modules/mavlink/mavlink_receiver.cpp``,
``MavlinkReceiver::handle_message_set_mode``: param1 ``base_mode``, param2/param3 the main and sub
mode unpacked from ``custom_mode``), and Commander's answer goes back as a COMMAND_ACK for
command 176 (``src/modules/mavlink/mavlink_main.cpp`` sends every ``vehicle_command_ack`` that
is not ``from_external``).

ArduPilot (``libraries/GCS_MAVLink/GCS_Common.cpp``, ``GCS_MAVLINK::_set_mode_common``, which
both ``handle_command_do_set_mode`` (param1 base mode, param2 custom mode as ``uint32_t``) and
``handle_set_mode`` call): "only accept custom modes". With MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
the custom mode is the mode number: ACCEPTED, or FAILED when ``AP_Vehicle::set_mode`` refuses
it (an unknown number, or a mode whose ``init`` fails). A base mode of exactly
MAV_MODE_FLAG_DECODE_POSITION_SAFETY sets the safety switch (custom mode 0: off, ACCEPTED; 1:
on, FAILED when the board cannot, as the simulated vehicle, which has no safety switch; any
other: DENIED); every other base mode is DENIED. ``handle_set_mode`` answers the SET_MODE message
with a COMMAND_ACK whose command is 11 (MAVLINK_MSG_ID_SET_MODE), to the sender.

Modes the firmware has but this simulator does not fly (ALTCTL, ACRO, ...) are answered
MAV_RESULT_UNSUPPORTED and counted ``unknown_mode``; values that are not numbers at all (NaN,
infinite, out of the C cast's range) are DENIED and counted ``invalid_value``.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import common as mavlink

from sitl_bridge.autopilot.mode_wire import mode_from_custom_mode, mode_from_name
from sitl_bridge.mavlink.dialects.px4 import MAIN_MODE_AUTO, pack

if TYPE_CHECKING:
    from sitl_bridge.autopilot.handler import VehicleHandler

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
DENIED = mavlink.MAV_RESULT_DENIED
FAILED = mavlink.MAV_RESULT_FAILED
TEMPORARILY_REJECTED = mavlink.MAV_RESULT_TEMPORARILY_REJECTED
UNSUPPORTED = mavlink.MAV_RESULT_UNSUPPORTED
CUSTOM_MODE_ENABLED = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED

#: PX4_CUSTOM_MAIN_MODE_* that Commander's DO_SET_MODE case maps to a navigation state
#: (``px4_custom_mode.h``: MANUAL 1, ALTCTL 2, POSCTL 3, AUTO 4, ACRO 5, OFFBOARD 6, STABILIZED 7).
PX4_COMMANDER_MAIN_MODES = frozenset(range(1, 8))
#: PX4_CUSTOM_SUB_MODE_AUTO_* of that case's AUTO switch: TAKEOFF 2, LOITER 3, MISSION 4, RTL 5,
#: LAND 6, FOLLOW_TARGET 8, PRECLAND 9, EXTERNAL1-8 11-18 (not READY 1, 7, VTOL_TAKEOFF 10).
PX4_COMMANDER_AUTO_SUB_MODES = frozenset({2, 3, 4, 5, 6, 8, 9, *range(11, 19)})


def c_uint(value: float, bits: int) -> int | None:
    """``value`` cast to a C unsigned integer of ``bits`` bits (truncated toward zero), or None
    where C's cast has no defined result (NaN, infinite, out of range)."""
    if not math.isfinite(value) or not 0 <= value < 2 ** bits:
        return None
    return int(value)


def _base_mode_choice(base: int) -> str | None:
    """PX4's mode name chosen by base-mode flags alone (no custom mode flag), or None: no change."""
    if base & mavlink.MAV_MODE_FLAG_AUTO_ENABLED:
        return "MISSION"
    if base & mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED:
        if base & mavlink.MAV_MODE_FLAG_GUIDED_ENABLED:
            return "POSCTL"
        return "STABILIZED" if base & mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED else "MANUAL"
    return None


def px4_set_mode(h: VehicleHandler, base_mode: float, main_mode: float, sub_mode: float, now_s: float) -> int:
    """The MAV_RESULT of PX4's DO_SET_MODE with these params (module docstring); switches the mode."""
    base, main, sub = c_uint(base_mode, 8), c_uint(main_mode, 8), c_uint(sub_mode, 8)
    if base is None or main is None or sub is None:
        h.rejects["invalid_value"] += 1
        return DENIED
    dialect = h.ap.config.dialect
    if base & CUSTOM_MODE_ENABLED:
        if main == MAIN_MODE_AUTO and sub != 0 and sub not in PX4_COMMANDER_AUTO_SUB_MODES:
            h.rejects["unknown_mode"] += 1
            h.ap.statustext(mavlink.MAV_SEVERITY_CRITICAL, "Unsupported auto mode")
            return TEMPORARILY_REJECTED
        if main not in PX4_COMMANDER_MAIN_MODES:
            h.rejects["unknown_mode"] += 1
            return ACCEPTED  # Commander finds no navigation state: nothing changes, and says ACCEPTED
        if main == MAIN_MODE_AUTO:
            name = "MISSION" if sub == 0 else dialect.decode_mode(pack(main, sub))
        else:
            name = dialect.decode_mode(pack(main))
    else:
        name = _base_mode_choice(base)
        if name is None:
            return ACCEPTED
    mode = mode_from_name(name, dialect)
    if mode is None:  # a mode PX4 has that this simulator does not fly
        h.rejects["unknown_mode"] += 1
        return UNSUPPORTED
    return h.ap.set_mode(mode, now_s)


def px4_set_mode_message(h: VehicleHandler, base_mode: int, custom_mode: int, now_s: float) -> int:
    """SET_MODE as PX4 runs it: the DO_SET_MODE of ``base_mode`` and the main and sub mode
    unpacked from ``custom_mode`` (``union px4_custom_mode``: bits 16-23 and 24-31)."""
    return px4_set_mode(h, float(base_mode), float((custom_mode >> 16) & 0xFF), float((custom_mode >> 24) & 0xFF),
                        now_s)


def ardupilot_set_mode(h: VehicleHandler, base_mode: float, custom_mode: float, now_s: float) -> int:
    """The MAV_RESULT of ArduPilot's ``_set_mode_common`` (module docstring); switches the mode."""
    base, custom = c_uint(base_mode, 8), c_uint(custom_mode, 32)
    if base is None or custom is None:
        h.rejects["invalid_value"] += 1
        return DENIED
    if base & CUSTOM_MODE_ENABLED:
        mode = mode_from_custom_mode(custom, h.ap.config.dialect)
        if mode is None:
            h.rejects["unknown_mode"] += 1
            h.ap.statustext(mavlink.MAV_SEVERITY_WARNING, f"Mode change to {custom} failed: unknown mode")
            return FAILED
        return h.ap.set_mode(mode, now_s)
    if base == mavlink.MAV_MODE_FLAG_DECODE_POSITION_SAFETY:
        return {0: ACCEPTED, 1: FAILED}.get(custom, DENIED)  # safety off / on (no switch to turn on)
    h.rejects["invalid_value"] += 1
    return DENIED
