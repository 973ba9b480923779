"""Which firmware the server impersonates (``swarmsearch sitl --autopilot NAME``): for each
personality, the autopilot class, its parameter table, its stream schedule and its message
handler. The fleet and the server build every vehicle through :func:`personality_named`.

A new personality is one :class:`Personality` row in :data:`PERSONALITIES` (with its dialect in
:mod:`sitl_bridge.mavlink.dialects` and its behaviour in its own ``sitl_bridge/autopilot`` module).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from sitl_bridge.autopilot.arducopter import ArduCopterAutopilot
from sitl_bridge.autopilot.arducopter_handler import ArduCopterHandler, ArduCopterStreamSchedule
from sitl_bridge.autopilot.arducopter_params import ArduCopterParamTable, arducopter_specs
from sitl_bridge.autopilot.autopilot import Autopilot
from sitl_bridge.autopilot.handler import VehicleHandler
from sitl_bridge.autopilot.params import ParamSpec, ParamTable, default_specs
from sitl_bridge.autopilot.telemetry import StreamSchedule
from sitl_bridge.mavlink.dialects import ARDUPILOT, PX4, Dialect


@dataclass(frozen=True)
class Personality:
    """One simulated firmware: ``specs(sysid, fence_max_alt_m)`` its parameters, read through
    ``param_table``; ``autopilot``, ``schedule`` and ``handler`` the classes of one vehicle."""

    name: str
    dialect: Dialect
    autopilot: type[Autopilot]
    specs: Callable[[int, float], tuple[ParamSpec, ...]]
    param_table: type[ParamTable]
    schedule: type[StreamSchedule]
    handler: type[VehicleHandler]


PERSONALITIES: dict[str, Personality] = {
    "px4": Personality("px4", PX4, Autopilot, default_specs, ParamTable, StreamSchedule, VehicleHandler),
    "ardupilot": Personality("ardupilot", ARDUPILOT, ArduCopterAutopilot, arducopter_specs, ArduCopterParamTable,
                             ArduCopterStreamSchedule, ArduCopterHandler),
}


def personality_named(name: str) -> Personality:
    """The personality called ``name``; ValueError naming the known ones."""
    try:
        return PERSONALITIES[name]
    except KeyError:
        raise ValueError(f"unknown autopilot {name!r}; known: {', '.join(sorted(PERSONALITIES))}") from None


def personality_of(dialect: Dialect) -> Personality:
    """The personality speaking ``dialect``."""
    return next(p for p in PERSONALITIES.values() if p.dialect is dialect)


def horizontal_accel_m_s2(name: str) -> float:
    """The horizontal acceleration, m/s^2, that personality ``name``'s vehicles fly velocity
    setpoints at by default: its table's ``MPC_ACC_HOR`` (PX4's own parameter; ArduCopter's
    ``WPNAV_ACCEL`` / 100 through :class:`ArduCopterParamTable`), the limit the fleet gives the
    vehicle model. The launcher hands it to each agent as ``--brake-accel``."""
    personality = personality_named(name)
    table = personality.param_table(personality.specs(1, 100.0))
    return float(table["MPC_ACC_HOR"])
