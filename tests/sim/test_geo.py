"""Frames: world units, local NED metres and geodetic coordinates around home."""

import math

import numpy as np
import pytest

from sim.geo import EARTH_RADIUS_M, GeoOrigin, ned_m_to_world, world_to_ned_m, world_vel_to_ned_m_s

ZURICH = GeoOrigin(47.397742, 8.545594, 488.0)


def test_world_to_ned_swaps_axes_scales_and_flips_up():
    ned = world_to_ned_m([1.0, 2.0, 3.0], 10.0)
    np.testing.assert_allclose(ned, [20.0, 10.0, -30.0])


def test_world_ned_round_trip_batched():
    rng = np.random.default_rng(0)
    pts = rng.uniform(0, 14, size=(5, 7, 3))
    back = ned_m_to_world(world_to_ned_m(pts, 7.5), 7.5)
    assert back.shape == pts.shape
    np.testing.assert_allclose(back, pts, atol=1e-12)


def test_world_velocity_per_step_to_m_s():
    # 0.2 units per 0.5 s step north at 10 m per unit is 4 m/s north
    np.testing.assert_allclose(world_vel_to_ned_m_s([0.0, 0.2, 0.0], 10.0, 0.5), [4.0, 0.0, 0.0])


def test_origin_maps_to_home():
    np.testing.assert_allclose(ZURICH.ned_to_geodetic([0.0, 0.0, 0.0]), [47.397742, 8.545594, 488.0])


def test_north_metres_to_latitude_degrees():
    north = EARTH_RADIUS_M * math.radians(0.001)   # 0.001 degree of latitude (~111 m)
    lat, lon, alt = ZURICH.ned_to_geodetic([north, 0.0, -20.0])
    assert lat == pytest.approx(47.398742, abs=1e-9)
    assert lon == pytest.approx(8.545594, abs=1e-12)
    assert alt == pytest.approx(508.0)


def test_east_metres_shrink_with_cos_latitude():
    _, lon, _ = ZURICH.ned_to_geodetic([0.0, 100.0, 0.0])
    expected = math.degrees(100.0 / (EARTH_RADIUS_M * math.cos(math.radians(47.397742))))
    assert lon - 8.545594 == pytest.approx(expected, rel=1e-12)
    cos_lat = math.cos(math.radians(47.397742))
    assert 100.0 / ((lon - 8.545594) * 111_195.0) == pytest.approx(cos_lat, rel=1e-3)


def test_geodetic_round_trip_and_scalar_form():
    rng = np.random.default_rng(1)
    ned = rng.uniform(-500, 500, size=(100, 3))
    geo = ZURICH.ned_to_geodetic(ned)
    np.testing.assert_allclose(ZURICH.geodetic_to_ned(geo), ned, atol=1e-6)
    for row, g in zip(ned[:5], geo[:5], strict=True):
        np.testing.assert_allclose(ZURICH.ned_to_geodetic_scalar(*row), g, rtol=0, atol=1e-12)


def test_origin_rejects_poles():
    with pytest.raises(ValueError, match="lat_deg"):
        GeoOrigin(89.5, 0.0, 0.0)
