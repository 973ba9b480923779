"""The shape of one autopilot dialect: what a MAVLink peer must know about a firmware family
beyond the common message set.

A :class:`Dialect` is data, frozen: the HEARTBEAT identity the firmware sends, its mode table
(names <-> HEARTBEAT ``custom_mode``, and how MAV_CMD_DO_SET_MODE carries a mode), which mode
fills each role a client needs (:class:`ModeRole`), the parameter names and units of the few
settings clients touch (:class:`ParamRole`), and the command semantics that differ between
firmwares (NAV_TAKEOFF's altitude reference, how to land, which streams must be asked for).

Both ends read it: the simulated autopilot encodes and decodes its modes through a dialect at
the MAVLink edge, and the agent's pymavlink link picks one from the vehicle's HEARTBEAT.
Mode names are the words a link reports (``VehicleTelemetry.flight_mode``).
"""

from __future__ import annotations

import enum
import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Protocol

if sys.version_info >= (3, 11):
    from enum import StrEnum
else:  # Python 3.10, the project's floor, has no enum.StrEnum: the same behaviour, as 3.11 defines it

    class StrEnum(str, enum.Enum):
        """A str enum whose ``auto()`` values are the lower-case member names (enum.StrEnum of 3.11)."""

        @staticmethod
        def _generate_next_value_(name: str, start: int, count: int, last_values: list[str]) -> str:
            return name.lower()

        def __str__(self) -> str:
            return str(self.value)

        def __format__(self, format_spec: str) -> str:
            return str.__format__(str(self.value), format_spec)


class ModeRole(StrEnum):
    """What a client asks a vehicle to do, whatever the firmware calls the mode that does it."""

    OFFBOARD = enum.auto()  # follow setpoints streamed by a companion / GCS
    HOLD = enum.auto()  # hover in place
    LAND = enum.auto()  # descend and land where it is
    RTL = enum.auto()  # return to the launch point and land
    TAKEOFF = enum.auto()  # climb to the takeoff altitude
    MISSION = enum.auto()  # fly the uploaded mission
    POSITION = enum.auto()  # pilot-assisted position control
    MANUAL = enum.auto()  # pilot attitude control, the boot mode of ArduCopter (STABILIZE)
    BRAKE = enum.auto()  # stop as fast as possible and hold there (ArduCopter BRAKE)


#: The roles every dialect must fill (the link's offboard, hold, land and RTL calls).
REQUIRED_ROLES = frozenset({ModeRole.OFFBOARD, ModeRole.HOLD, ModeRole.LAND, ModeRole.RTL})


class ParamRole(StrEnum):
    """Settings whose parameter names (and units) differ between firmwares."""

    TAKEOFF_ALTITUDE = enum.auto()  # default takeoff height above home
    RTL_ALTITUDE = enum.auto()  # return altitude above home
    GEOFENCE_ACTION = enum.auto()  # what a fence breach does (the values differ too)
    GEOFENCE_MAX_HORIZONTAL = enum.auto()  # fence distance from home
    GEOFENCE_MAX_ALTITUDE = enum.auto()  # fence height above home
    OFFBOARD_LOSS_TIMEOUT = enum.auto()  # setpoint silence before the failsafe


class AltitudeReference(enum.Enum):
    """What NAV_TAKEOFF's param7 altitude is measured from."""

    AMSL = enum.auto()  # metres above mean sea level
    HOME = enum.auto()  # metres above the home position


@dataclass(frozen=True)
class ParamName:
    """One parameter of a firmware: ``name`` on the wire, ``unit`` of its value, and
    ``si_per_unit`` to convert (SI value = wire value * ``si_per_unit``; 1 for an enum)."""

    name: str
    unit: str
    si_per_unit: float = 1.0

    def to_si(self, value: float) -> float:
        """The wire value in SI units (m, s)."""
        return value * self.si_per_unit

    def from_si(self, value_si: float) -> float:
        """The wire value for an SI quantity."""
        return value_si / self.si_per_unit


class ModeCodec(Protocol):
    """How a firmware packs a mode into HEARTBEAT ``custom_mode`` and DO_SET_MODE params."""

    def canonical(self, custom_mode: int) -> int:
        """``custom_mode`` with the bits this firmware ignores cleared (the table key)."""
        ...

    def set_mode_params(self, custom_mode: int, armed: bool) -> tuple[float, float, float]:
        """MAV_CMD_DO_SET_MODE params 1-3 that select ``custom_mode``."""
        ...

    def from_set_mode_params(self, param2: float, param3: float) -> int | None:
        """The ``custom_mode`` DO_SET_MODE params 2-3 select; None if they cannot name one."""
        ...


def as_uint(value: float, bits: int) -> int | None:
    """``value`` as an unsigned integer of ``bits`` bits, or None if it is not exactly one."""
    if not math.isfinite(value) or value != int(value) or not 0 <= value < 2 ** bits:
        return None
    return int(value)


@dataclass(frozen=True, eq=False, repr=False)
class Dialect:
    """One autopilot family as MAVLink peers see it (see the module docstring); compared by
    identity (each dialect is one module-level instance).

    ``autopilot``/``vehicle_type`` are the HEARTBEAT's MAV_AUTOPILOT_* and MAV_TYPE_*;
    ``capabilities`` and ``flight_sw_version`` what AUTOPILOT_VERSION reports (None: not
    modelled). ``modes`` maps each mode name to its canonical ``custom_mode``; ``roles`` names
    the mode that fills each :class:`ModeRole`. ``params`` are the parameters of
    :class:`ParamRole`. ``takeoff_altitude`` is NAV_TAKEOFF param7's reference;
    ``land_by_command`` says the link lands with MAV_CMD_NAV_LAND (else by the LAND role's
    mode); ``arm_in_mode`` is the mode to select before arming (None: any);
    ``stream_rates_hz`` the streams (msgid -> Hz) the firmware sends only when asked.
    """

    name: str
    autopilot: int
    vehicle_type: int
    codec: ModeCodec
    modes: Mapping[str, int]
    roles: Mapping[ModeRole, str]
    params: Mapping[ParamRole, ParamName]
    takeoff_altitude: AltitudeReference
    land_by_command: bool
    arm_in_mode: str | None = None
    stream_rates_hz: Mapping[int, float] = field(default_factory=dict)
    capabilities: int | None = None
    flight_sw_version: int | None = None
    _names: Mapping[int, str] = field(init=False, repr=False)
    _role_of: Mapping[str, ModeRole] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        numbers = list(self.modes.values())
        if len(set(numbers)) != len(numbers):
            raise ValueError(f"dialect {self.name}: two modes share a custom_mode")
        if any(self.codec.canonical(n) != n for n in numbers):
            raise ValueError(f"dialect {self.name}: a mode's custom_mode is not canonical")
        missing = REQUIRED_ROLES - set(self.roles)
        unknown = {mode for mode in self.roles.values() if mode not in self.modes}
        if self.arm_in_mode is not None and self.arm_in_mode not in self.modes:
            unknown.add(self.arm_in_mode)
        if missing or unknown:
            raise ValueError(f"dialect {self.name}: roles missing {sorted(missing)}, unknown modes {sorted(unknown)}")
        object.__setattr__(self, "_names", {number: name for name, number in self.modes.items()})
        object.__setattr__(self, "_role_of", {mode: role for role, mode in self.roles.items()})

    def __repr__(self) -> str:
        return f"Dialect({self.name!r})"

    # --- modes ----------------------------------------------------------------------
    def decode_mode(self, custom_mode: int) -> str | None:
        """The mode name of a HEARTBEAT / SET_MODE ``custom_mode`` (uint32), or None."""
        return self._names.get(self.codec.canonical(int(custom_mode)))

    def mode_name(self, custom_mode: int) -> str:
        """Like :meth:`decode_mode`, but ``UNKNOWN(n)`` for a number outside the table."""
        return self.decode_mode(custom_mode) or f"UNKNOWN({custom_mode})"

    def custom_mode(self, mode: str) -> int:
        """The HEARTBEAT ``custom_mode`` of mode ``mode``; ValueError for a name not in the table."""
        try:
            return self.modes[mode]
        except KeyError:
            raise ValueError(f"dialect {self.name} has no mode {mode!r}") from None

    def set_mode_params(self, mode: str, armed: bool) -> tuple[float, float, float]:
        """MAV_CMD_DO_SET_MODE params 1-3 that select ``mode``."""
        return self.codec.set_mode_params(self.custom_mode(mode), armed)

    def mode_from_set_mode(self, param2: float, param3: float) -> str | None:
        """The mode DO_SET_MODE params 2-3 select, or None (not integral, out of range, unknown)."""
        custom_mode = self.codec.from_set_mode_params(param2, param3)
        return None if custom_mode is None else self.decode_mode(custom_mode)

    # --- roles ----------------------------------------------------------------------
    def role_mode(self, role: ModeRole) -> str | None:
        """The mode that fills ``role`` in this firmware, or None if none does."""
        return self.roles.get(role)

    def role_of(self, mode: str) -> ModeRole | None:
        """The role mode ``mode`` fills, or None."""
        return self._role_of.get(mode)

    @property
    def offboard_mode(self) -> str:
        return self.roles[ModeRole.OFFBOARD]

    @property
    def hold_mode(self) -> str:
        return self.roles[ModeRole.HOLD]

    @property
    def land_mode(self) -> str:
        return self.roles[ModeRole.LAND]

    @property
    def rtl_mode(self) -> str:
        return self.roles[ModeRole.RTL]

    # --- parameters -----------------------------------------------------------------
    def param(self, role: ParamRole) -> ParamName:
        """The parameter for ``role``; LookupError if this dialect does not name one."""
        try:
            return self.params[role]
        except KeyError:
            raise LookupError(f"dialect {self.name} names no {role.value} parameter") from None
