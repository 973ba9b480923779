"""The geofence a client uploads (MAV_MISSION_TYPE_FENCE items): polygons and circles, each an
inclusion or an exclusion zone, in local NED metres.

The horizontal test is PX4's (``src/modules/navigator/geofence.cpp``, the loop over
``_polygons`` with ``inside_inclusion``, ``outside_exclusion`` and ``had_inclusion_areas``):
a point violates the fence when it lies inside any exclusion zone, or when there are
inclusion zones and it lies in none of them. An empty fence allows everything. What a
breach does is GF_ACTION (:meth:`sitl_bridge.autopilot.autopilot.Autopilot.fence_breach`).

Polygon vertices are consecutive items of one polygon command whose param1 is the vertex
count (MAVLink's MAV_CMD_NAV_FENCE_POLYGON_VERTEX_*); a circle item is its centre with the
radius in param1 (m). Return points (MAV_CMD_NAV_FENCE_RETURN_POINT) are kept in the list but
not flown.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

from sitl_bridge.autopilot.mission_items import FENCE_CIRCLE, FENCE_POLYGON, MissionItem

INCLUSION = frozenset({mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION})

#: (lat_deg, lon_deg) -> (north_m, east_m) in the vehicle's local NED frame.
ToNorthEast = Callable[[float, float], tuple[float, float]]


@dataclass(frozen=True)
class FenceZone:
    """One zone: ``vertices_ne_m`` ((north, east) m) for a polygon, or ``centre_ne_m`` and
    ``radius_m`` for a circle; ``inclusion`` says which side is allowed."""

    inclusion: bool
    vertices_ne_m: tuple[tuple[float, float], ...] = ()
    centre_ne_m: tuple[float, float] = (0.0, 0.0)
    radius_m: float = 0.0

    def contains(self, north_m: float, east_m: float) -> bool:
        if not self.vertices_ne_m:
            return math.hypot(north_m - self.centre_ne_m[0], east_m - self.centre_ne_m[1]) <= self.radius_m
        return _inside_polygon(self.vertices_ne_m, north_m, east_m)


def _inside_polygon(vertices: Sequence[tuple[float, float]], north_m: float, east_m: float) -> bool:
    """Even-odd rule (a ray along +east), as PX4's ``Geofence::insidePolygon``."""
    inside = False
    j = len(vertices) - 1
    for i, (ni, ei) in enumerate(vertices):
        nj, ej = vertices[j]
        if (ni > north_m) != (nj > north_m) and east_m < (ej - ei) * (north_m - ni) / (nj - ni) + ei:
            inside = not inside
        j = i
    return inside


class Geofence:
    """The zones of an uploaded fence list (module docstring)."""

    def __init__(self, zones: Sequence[FenceZone] = ()) -> None:
        self.zones = tuple(zones)

    @classmethod
    def from_items(cls, items: Sequence[MissionItem], to_north_east: ToNorthEast) -> Geofence:
        """Zones of fence ``items`` (already checked by :func:`.mission_items.check_item`);
        a polygon cut short by the end of the list or by another command is dropped."""
        zones: list[FenceZone] = []
        k = 0
        while k < len(items):
            item = items[k]
            if item.command in FENCE_CIRCLE:
                zones.append(FenceZone(item.command in INCLUSION, centre_ne_m=to_north_east(item.lat_deg, item.lon_deg),
                                       radius_m=float(item.params[0])))
                k += 1
            elif item.command in FENCE_POLYGON:
                n = round(item.params[0])
                group = items[k:k + n]
                if len(group) == n and all(g.command == item.command for g in group):
                    zones.append(FenceZone(item.command in INCLUSION,
                                           vertices_ne_m=tuple(to_north_east(g.lat_deg, g.lon_deg) for g in group)))
                k += max(n, 1)
            else:
                k += 1
        return cls(zones)

    def __bool__(self) -> bool:
        return bool(self.zones)

    def violation(self, north_m: float, east_m: float) -> str | None:
        """Why (north, east) breaks the fence, or None when it is allowed."""
        inclusions = [z for z in self.zones if z.inclusion]
        if any(z.contains(north_m, east_m) for z in self.zones if not z.inclusion):
            return "inside an exclusion zone"
        if inclusions and not any(z.contains(north_m, east_m) for z in inclusions):
            return "outside the inclusion zones"
        return None
