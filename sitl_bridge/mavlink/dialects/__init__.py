"""One dialect table per autopilot family (:class:`~.base.Dialect`), and how a peer finds one.

A new autopilot dialect is one new module here (its mode table, roles, parameters and command
semantics as a :class:`~.base.Dialect`) and one line in :data:`DIALECTS`.
"""

from __future__ import annotations

from sitl_bridge.mavlink.dialects.ardupilot import ARDUPILOT
from sitl_bridge.mavlink.dialects.base import (
    AltitudeReference,
    Dialect,
    ModeRole,
    ParamName,
    ParamRole,
)
from sitl_bridge.mavlink.dialects.px4 import PX4

#: Every dialect, by name. A HEARTBEAT ``autopilot`` value belongs to at most one of them.
DIALECTS: dict[str, Dialect] = {dialect.name: dialect for dialect in (PX4, ARDUPILOT)}

__all__ = ["ARDUPILOT", "DIALECTS", "PX4", "AltitudeReference", "Dialect", "ModeRole", "ParamName", "ParamRole",
           "dialect_for", "dialect_named"]


def dialect_for(heartbeat_autopilot: int) -> Dialect | None:
    """The dialect of a HEARTBEAT ``autopilot`` (MAV_AUTOPILOT_*) value; None for a
    non-autopilot (MAV_AUTOPILOT_INVALID: a ground station) or a family without a table."""
    return next((d for d in DIALECTS.values() if d.autopilot == heartbeat_autopilot), None)


def dialect_named(name: str) -> Dialect:
    """The dialect called ``name`` (``"px4"``, ``"ardupilot"``); ValueError naming the known ones."""
    try:
        return DIALECTS[name]
    except KeyError:
        raise ValueError(f"unknown autopilot dialect {name!r}; known: {', '.join(sorted(DIALECTS))}") from None
