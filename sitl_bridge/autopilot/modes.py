"""The flight modes the simulated firmware flies: an internal enum, not a wire encoding.

What a mode is called on the wire (HEARTBEAT ``custom_mode``, DO_SET_MODE params, SET_MODE)
belongs to the vehicle's dialect and is translated at the MAVLink edge only
(:mod:`sitl_bridge.autopilot.mode_wire`).
"""

from __future__ import annotations

import enum


class FlightMode(enum.Enum):
    """A mode of the simulated multicopter (PX4's names for what each does, in brackets)."""

    POSITION = enum.auto()  # pilot position control [POSCTL]: refused, no manual control
    OFFBOARD = enum.auto()  # follow streamed setpoints [OFFBOARD]
    TAKEOFF = enum.auto()  # climb to the takeoff altitude, then HOLD [AUTO.TAKEOFF]
    HOLD = enum.auto()  # hover at the braking point [AUTO.LOITER]
    MISSION = enum.auto()  # fly the mission [AUTO.MISSION]: refused, no mission
    RTL = enum.auto()  # climb, fly home, land [AUTO.RTL]
    LAND = enum.auto()  # land in place [AUTO.LAND]
    MANUAL = enum.auto()  # pilot attitude control [ArduCopter STABILIZE; PX4's MANUAL is not flown]
    BRAKE = enum.auto()  # stop at once and hold [ArduCopter BRAKE; PX4 has none]
