"""The simulated firmware's modes on the wire: :class:`~sitl_bridge.autopilot.modes.FlightMode`
to and from a dialect's HEARTBEAT ``custom_mode`` and MAV_CMD_DO_SET_MODE params.

A flight mode is found on the wire through the :class:`~sitl_bridge.mavlink.dialects.ModeRole`
it fills: the dialect names the mode of each role (PX4: HOLD is ``AUTO.LOITER``, RTL is
``AUTO.RTL``, ...). A wire mode that fills no role this firmware flies decodes to None.
"""

from __future__ import annotations

from sitl_bridge.autopilot.modes import FlightMode
from sitl_bridge.mavlink.dialects import Dialect, ModeRole

#: The role each flight mode fills.
ROLE_OF_MODE: dict[FlightMode, ModeRole] = {
    FlightMode.POSITION: ModeRole.POSITION,
    FlightMode.OFFBOARD: ModeRole.OFFBOARD,
    FlightMode.TAKEOFF: ModeRole.TAKEOFF,
    FlightMode.HOLD: ModeRole.HOLD,
    FlightMode.MISSION: ModeRole.MISSION,
    FlightMode.RTL: ModeRole.RTL,
    FlightMode.LAND: ModeRole.LAND,
    FlightMode.MANUAL: ModeRole.MANUAL,
    FlightMode.BRAKE: ModeRole.BRAKE,
}
_MODE_OF_ROLE = {role: mode for mode, role in ROLE_OF_MODE.items()}


def wire_name(mode: FlightMode, dialect: Dialect) -> str:
    """The dialect's name of ``mode``; ValueError if the dialect has no mode for its role."""
    name = dialect.role_mode(ROLE_OF_MODE[mode])
    if name is None:
        raise ValueError(f"dialect {dialect.name} has no mode for {mode.name}")
    return name


def custom_mode_of(mode: FlightMode, dialect: Dialect) -> int:
    """HEARTBEAT ``custom_mode`` of ``mode`` in ``dialect``."""
    return dialect.custom_mode(wire_name(mode, dialect))


def _flown(name: str | None, dialect: Dialect) -> FlightMode | None:
    role = None if name is None else dialect.role_of(name)
    return None if role is None else _MODE_OF_ROLE.get(role)


def mode_from_name(name: str | None, dialect: Dialect) -> FlightMode | None:
    """The flown mode the dialect's mode ``name`` is, or None (no such name, or not flown here)."""
    return _flown(name, dialect)


def mode_from_custom_mode(value: int, dialect: Dialect) -> FlightMode | None:
    """The flown mode a SET_MODE / HEARTBEAT ``custom_mode`` (uint32) names, or None."""
    return _flown(dialect.decode_mode(value), dialect)


def mode_from_set_mode(param2: float, param3: float, dialect: Dialect) -> FlightMode | None:
    """The flown mode DO_SET_MODE params 2-3 ask for, or None if this firmware does not fly it.
    Non-integral, out-of-range or non-finite values give None."""
    return _flown(dialect.mode_from_set_mode(param2, param3), dialect)
