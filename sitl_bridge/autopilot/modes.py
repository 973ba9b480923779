"""PX4 flight modes as MAVLink HEARTBEAT ``custom_mode`` values.

PX4 packs ``custom_mode = (main_mode << 16) | (sub_mode << 24)`` (``px4_custom_mode.h``);
DO_SET_MODE carries the main mode in param2 and the sub mode in param3.
"""

from __future__ import annotations

from enum import IntEnum


class MainMode(IntEnum):
    """PX4_CUSTOM_MAIN_MODE_*."""

    MANUAL = 1
    ALTCTL = 2
    POSCTL = 3
    AUTO = 4
    ACRO = 5
    OFFBOARD = 6
    STABILIZED = 7


class AutoSubMode(IntEnum):
    """PX4_CUSTOM_SUB_MODE_AUTO_*."""

    READY = 1
    TAKEOFF = 2
    LOITER = 3
    MISSION = 4
    RTL = 5
    LAND = 6


class FlightMode(IntEnum):
    """The modes this autopilot flies, valued by their PX4 ``custom_mode``."""

    POSCTL = (MainMode.POSCTL << 16)
    OFFBOARD = (MainMode.OFFBOARD << 16)
    TAKEOFF = (MainMode.AUTO << 16) | (AutoSubMode.TAKEOFF << 24)
    HOLD = (MainMode.AUTO << 16) | (AutoSubMode.LOITER << 24)
    MISSION = (MainMode.AUTO << 16) | (AutoSubMode.MISSION << 24)
    RTL = (MainMode.AUTO << 16) | (AutoSubMode.RTL << 24)
    LAND = (MainMode.AUTO << 16) | (AutoSubMode.LAND << 24)


def custom_mode(main_mode: int, sub_mode: int = 0) -> int:
    """PX4 ``custom_mode`` from a main and a sub mode."""
    return (int(main_mode) << 16) | (int(sub_mode) << 24)


def mode_from_set_mode(main_mode: float, sub_mode: float) -> FlightMode | None:
    """The flight mode DO_SET_MODE asks for (param2 main, param3 sub), or None if this
    autopilot does not fly it. Non-integral or non-finite values give None."""
    try:
        main_i, sub_i = int(main_mode), int(sub_mode)
    except (ValueError, OverflowError):
        return None
    if main_i != main_mode or sub_i != sub_mode or not (0 <= main_i < 256 and 0 <= sub_i < 256):
        return None
    if main_i != MainMode.AUTO:
        sub_i = 0
    try:
        return FlightMode(custom_mode(main_i, sub_i))
    except ValueError:
        return None


def mode_from_custom_mode(value: int) -> FlightMode | None:
    """Decode a SET_MODE ``custom_mode`` (uint32) into a flown mode, or None."""
    main_i, sub_i = (value >> 16) & 0xFF, (value >> 24) & 0xFF
    return mode_from_set_mode(main_i, sub_i)
