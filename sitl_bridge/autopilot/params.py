"""The autopilot's parameters and the MAVLink parameter protocol.

A small, real PX4 parameter set: names, types and defaults as PX4 has them, with the
ranges PX4 documents. Integers travel PX4-style, packed bytewise into PARAM_VALUE's float
field (AUTOPILOT_VERSION advertises MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE).

PARAM_SET with an unknown name is ignored (PX4 sends nothing); a value that is not finite
or out of range is refused: the current value is sent back unchanged and the refusal
counted, so a client always sees what the autopilot holds.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterator
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

REAL32 = mavlink.MAV_PARAM_TYPE_REAL32
INT32 = mavlink.MAV_PARAM_TYPE_INT32

_INT32 = struct.Struct("<i")
_FLOAT = struct.Struct("<f")


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: PX4 name, MAV_PARAM_TYPE, default and allowed range (inclusive)."""

    name: str
    param_type: int
    default: float
    min_value: float
    max_value: float
    description: str


def default_specs(sysid: int, fence_max_alt_m: float) -> tuple[ParamSpec, ...]:
    """The parameter set of vehicle ``sysid``; ``fence_max_alt_m`` bounds RTL_RETURN_ALT."""
    rtl_alt = max(2.0, min(30.0, fence_max_alt_m - 2.0))
    return (
        ParamSpec("MIS_TAKEOFF_ALT", REAL32, 2.5, 0.0, 1000.0, "takeoff altitude above home, m"),
        ParamSpec("COM_OF_LOSS_T", REAL32, 1.0, 0.0, 60.0, "offboard loss timeout, s"),
        ParamSpec("COM_DISARM_LAND", REAL32, 2.0, -1.0, 20.0, "disarm this long after landing, s (<0 off)"),
        ParamSpec("COM_DISARM_PRFLT", REAL32, 10.0, -1.0, 20.0,
                  "disarm this long after arming without takeoff, s (<=0 off)"),
        ParamSpec("MPC_XY_VEL_MAX", REAL32, 12.0, 0.0, 20.0, "horizontal speed limit, m/s"),
        ParamSpec("MPC_Z_VEL_MAX_UP", REAL32, 3.0, 0.5, 8.0, "climb speed limit, m/s"),
        ParamSpec("MPC_Z_VEL_MAX_DN", REAL32, 1.5, 0.5, 4.0, "descent speed limit, m/s"),
        ParamSpec("MPC_ACC_HOR", REAL32, 3.0, 2.0, 15.0, "horizontal acceleration, m/s^2"),
        ParamSpec("MPC_TKO_SPEED", REAL32, 1.5, 1.0, 5.0, "takeoff climb speed, m/s"),
        ParamSpec("MPC_LAND_SPEED", REAL32, 0.7, 0.6, 4.0, "landing descent speed near ground, m/s"),
        ParamSpec("MPC_LAND_ALT2", REAL32, 5.0, 0.0, 122.0, "below this height land at MPC_LAND_SPEED, m"),
        ParamSpec("RTL_RETURN_ALT", REAL32, rtl_alt, 0.0, 1000.0, "return altitude above home, m"),
        ParamSpec("GF_ACTION", INT32, 2, 0, 5, "geofence breach action: 0 none 1 warn 2 hold 3 RTL 4 term 5 land"),
        ParamSpec("GF_MAX_HOR_DIST", REAL32, 0.0, 0.0, 10000.0, "max horizontal distance from home, m (0 off)"),
        ParamSpec("GF_MAX_VER_DIST", REAL32, 0.0, 0.0, 10000.0, "max height above home, m (0 off)"),
        ParamSpec("MAV_SYS_ID", INT32, sysid, 1, 250, "this vehicle's MAVLink system id (read-only here)"),
    )


def int_to_wire(value: int) -> float:
    """PX4 bytewise encoding: the float whose bytes are the int32's bytes."""
    return _FLOAT.unpack(_INT32.pack(int(value)))[0]


def wire_to_int(value: float) -> int:
    """Inverse of :func:`int_to_wire`."""
    return _INT32.unpack(_FLOAT.pack(value))[0]


class ParamTable:
    """Current values by name, in a fixed order that gives each its PARAM index."""

    def __init__(self, specs: tuple[ParamSpec, ...]) -> None:
        self._specs = specs
        self._index = {spec.name: i for i, spec in enumerate(specs)}
        self._values = {spec.name: float(spec.default) for spec in specs}
        self.refused = 0
        self.read_only = frozenset({"MAV_SYS_ID"})

    def __len__(self) -> int:
        return len(self._specs)

    def __iter__(self) -> Iterator[str]:
        return iter(spec.name for spec in self._specs)

    def __getitem__(self, name: str) -> float:
        return self._values[name]

    def index_of(self, name: str) -> int | None:
        return self._index.get(name)

    def spec(self, name: str) -> ParamSpec:
        return self._specs[self._index[name]]

    def set(self, name: str, value: float) -> None:
        """Set a value locally (not from the wire); raises ValueError if out of range."""
        spec = self.spec(name)
        if not math.isfinite(value) or not spec.min_value <= value <= spec.max_value:
            raise ValueError(f"parameter {name}: {value!r} outside [{spec.min_value}, {spec.max_value}]")
        self._values[name] = float(int(value)) if spec.param_type == INT32 else float(value)

    def value_message(self, index: int) -> mavlink.MAVLink_param_value_message:
        """PARAM_VALUE for the parameter at ``index``."""
        spec = self._specs[index]
        value = self._values[spec.name]
        wire = int_to_wire(int(value)) if spec.param_type == INT32 else value
        return mavlink.MAVLink_param_value_message(spec.name.encode(), wire, spec.param_type,
                                                   len(self._specs), index)

    def apply_param_set(self, name: str, wire_value: float, wire_type: int) -> int | None:
        """Handle PARAM_SET. Returns the index to answer with PARAM_VALUE, or None if the
        name is unknown. Refused values (non-finite, out of range, read-only) leave the
        parameter unchanged and count in :attr:`refused`."""
        index = self._index.get(name)
        if index is None:
            return None
        spec = self._specs[index]
        value = self._decode(spec, wire_value, wire_type)
        if (value is None or name in self.read_only or not math.isfinite(value)
                or not spec.min_value <= value <= spec.max_value):
            self.refused += 1
            return index
        self._values[name] = value
        return index

    @staticmethod
    def _decode(spec: ParamSpec, wire_value: float, wire_type: int) -> float | None:
        if spec.param_type == REAL32:
            return float(wire_value)
        if wire_type == REAL32:
            # A client that sends an integer as a plain float: accept integral values only.
            if math.isfinite(wire_value) and wire_value == int(wire_value):
                return float(int(wire_value))
            return None
        try:
            return float(wire_to_int(wire_value))
        except (struct.error, OverflowError):
            return None
