"""Frames: world units <-> local NED metres <-> latitude, longitude and altitude.

World frame (scenarios): x east, y north, z up, in world units, origin at a corner of the
space. Local NED (MAVLink): north, east, down in metres, origin at the world origin, which
sits at the scenario's home (latitude, longitude, altitude AMSL). So a world point p has
local NED ``(p_y * mpu, p_x * mpu, -p_z * mpu)`` with ``mpu`` the scenario's
``meters_per_unit``.

Geodetic conversion is a flat-earth (equirectangular) projection around home on a sphere
of radius :data:`EARTH_RADIUS_M` (PX4's ``CONSTANTS_RADIUS_OF_EARTH``):
``lat = lat0 + north / R``, ``lon = lon0 + east / (R cos lat0)``, ``alt = alt0 - down``.
Over the few hundred metres of a scenario it differs from PX4's azimuthal equidistant
projection by far less than a millimetre per 100 m, well under GPS resolution.

All functions take array-likes with the coordinate axis last, ``(..., 3)``, and return
float64 arrays of the same shape; no I/O, no clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: Earth radius used for the local projection, metres (PX4 ``CONSTANTS_RADIUS_OF_EARTH``).
EARTH_RADIUS_M = 6_371_000.0


def world_to_ned_m(pos_world: ArrayLike, meters_per_unit: float) -> NDArray[np.float64]:
    """World (x east, y north, z up; units) -> local NED metres, shape (..., 3)."""
    p = np.asarray(pos_world, dtype=np.float64)
    return np.stack((p[..., 1], p[..., 0], -p[..., 2]), axis=-1) * meters_per_unit


def ned_m_to_world(pos_ned_m: ArrayLike, meters_per_unit: float) -> NDArray[np.float64]:
    """Local NED metres -> world (x east, y north, z up; units), shape (..., 3)."""
    n = np.asarray(pos_ned_m, dtype=np.float64)
    return np.stack((n[..., 1], n[..., 0], -n[..., 2]), axis=-1) / meters_per_unit


def world_vel_to_ned_m_s(vel_world: ArrayLike, meters_per_unit: float, step_s: float) -> NDArray[np.float64]:
    """World velocity (units per step) -> NED velocity in m/s, shape (..., 3)."""
    return world_to_ned_m(vel_world, meters_per_unit) / step_s


@dataclass(frozen=True)
class GeoOrigin:
    """The geodetic point of the local NED origin (world origin): degrees, metres AMSL."""

    lat_deg: float
    lon_deg: float
    alt_m: float

    def __post_init__(self) -> None:
        if not (-89.0 <= self.lat_deg <= 89.0):
            raise ValueError(f"GeoOrigin.lat_deg must lie in [-89, 89] for the flat-earth projection, "
                             f"got {self.lat_deg}")
        if not (-180.0 <= self.lon_deg <= 180.0):
            raise ValueError(f"GeoOrigin.lon_deg must lie in [-180, 180], got {self.lon_deg}")

    def ned_to_geodetic(self, pos_ned_m: ArrayLike) -> NDArray[np.float64]:
        """Local NED metres (..., 3) -> (lat_deg, lon_deg, alt_m AMSL) (..., 3)."""
        n = np.asarray(pos_ned_m, dtype=np.float64)
        lat = self.lat_deg + np.degrees(n[..., 0] / EARTH_RADIUS_M)
        lon = self.lon_deg + np.degrees(n[..., 1] / (EARTH_RADIUS_M * math.cos(math.radians(self.lat_deg))))
        alt = self.alt_m - n[..., 2]
        return np.stack((lat, lon, alt), axis=-1)

    def geodetic_to_ned(self, geo: ArrayLike) -> NDArray[np.float64]:
        """(lat_deg, lon_deg, alt_m AMSL) (..., 3) -> local NED metres (..., 3)."""
        g = np.asarray(geo, dtype=np.float64)
        north = np.radians(g[..., 0] - self.lat_deg) * EARTH_RADIUS_M
        east = np.radians(g[..., 1] - self.lon_deg) * EARTH_RADIUS_M * math.cos(math.radians(self.lat_deg))
        down = self.alt_m - g[..., 2]
        return np.stack((north, east, down), axis=-1)

    def ned_to_geodetic_scalar(self, north_m: float, east_m: float,
                               down_m: float) -> tuple[float, float, float]:
        """The same as :meth:`ned_to_geodetic` for one point, in plain floats (hot paths)."""
        lat = self.lat_deg + math.degrees(north_m / EARTH_RADIUS_M)
        lon = self.lon_deg + math.degrees(east_m / (EARTH_RADIUS_M * math.cos(math.radians(self.lat_deg))))
        return lat, lon, self.alt_m - down_m
