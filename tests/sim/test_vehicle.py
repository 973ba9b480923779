"""Point-mass multicopter dynamics: limits, tracking, yaw, ground contact."""

import math

import numpy as np
import pytest

from sim.vehicle import (
    GRAVITY_M_S2,
    MulticopterBatch,
    MulticopterLimits,
    euler_to_quaternion,
    stopping_point_ned_m,
    velocity_to_reach,
    wrap_pi,
)

LIM = MulticopterLimits()
NAN2 = np.full(2, np.nan)


def run(batch, vel_sp, seconds, *, dt=0.01, yaw_sp=None, yaw_rate=None, motors=None, limits=LIM):
    n = batch.n
    yaw_sp = np.full(n, np.nan) if yaw_sp is None else yaw_sp
    yaw_rate = np.full(n, np.nan) if yaw_rate is None else yaw_rate
    motors = np.ones(n, dtype=bool) if motors is None else motors
    for _ in range(round(seconds / dt)):
        batch.step(np.asarray(vel_sp, dtype=float), yaw_sp, yaw_rate, motors, limits=limits, dt_s=dt)


def test_velocity_converges_and_distance_matches_integral():
    b = MulticopterBatch([[0.0, 0.0, -10.0]])
    run(b, [[3.0, 0.0, 0.0]], 5.0)
    assert b.vel_ned_m_s[0, 0] == pytest.approx(3.0, abs=1e-3)
    # the lag loses a bounded distance: ramp at 3 m/s^2 to 3 m/s costs ~0.5 * 3 * 1 s plus tau
    assert 15.0 - 2.0 < b.pos_ned_m[0, 0] < 15.0
    assert b.pos_ned_m[0, 2] == pytest.approx(-10.0)


def test_horizontal_acceleration_is_limited():
    b = MulticopterBatch([[0.0, 0.0, -10.0]])
    run(b, [[10.0, 10.0, 0.0]], 0.5)
    speed = math.hypot(*b.vel_ned_m_s[0, :2])
    assert speed == pytest.approx(LIM.accel_xy_m_s2 * 0.5, rel=0.05)
    assert np.hypot(*b.accel_ned_m_s2[0, :2]) <= LIM.accel_xy_m_s2 + 1e-9


def test_speed_limits_horizontal_and_vertical():
    b = MulticopterBatch([[0.0, 0.0, -50.0], [0.0, 0.0, -50.0]])
    run(b, [[30.0, 0.0, 0.0], [0.0, 0.0, 20.0]], 10.0)
    assert b.vel_ned_m_s[0, 0] == pytest.approx(LIM.speed_xy_m_s, rel=1e-3)
    assert b.vel_ned_m_s[1, 2] == pytest.approx(LIM.speed_down_m_s, rel=1e-3)
    c = MulticopterBatch([[0.0, 0.0, -5.0]])
    run(c, [[0.0, 0.0, -20.0]], 5.0)
    assert c.vel_ned_m_s[0, 2] == pytest.approx(-LIM.speed_up_m_s, rel=1e-3)


def test_per_vehicle_limits_broadcast():
    lim = MulticopterLimits(speed_xy_m_s=np.array([2.0, 5.0]))
    b = MulticopterBatch([[0.0, 0.0, -5.0], [0.0, 0.0, -5.0]])
    run(b, [[10.0, 0.0, 0.0], [10.0, 0.0, 0.0]], 5.0, limits=lim)
    np.testing.assert_allclose(b.vel_ned_m_s[:, 0], [2.0, 5.0], rtol=1e-3)


def test_ground_contact_stops_descent_and_sliding():
    b = MulticopterBatch([[0.0, 0.0, -0.5]])
    run(b, [[2.0, 0.0, 1.5]], 3.0)
    assert b.pos_ned_m[0, 2] == pytest.approx(0.0)
    assert b.on_ground[0]
    assert b.vel_ned_m_s[0, 2] == 0.0
    assert b.vel_ned_m_s[0, 0] == 0.0


def test_motors_off_falls_under_gravity():
    b = MulticopterBatch([[0.0, 0.0, -100.0]])
    run(b, [[0.0, 0.0, 0.0]], 1.0, motors=np.array([False]))
    assert b.pos_ned_m[0, 2] == pytest.approx(-100.0 + 0.5 * GRAVITY_M_S2, rel=0.01)
    run(b, [[0.0, 0.0, 0.0]], 10.0, motors=np.array([False]))
    assert b.on_ground[0]


def test_yaw_tracks_setpoint_through_wrap_at_rate_limit():
    b = MulticopterBatch([[0.0, 0.0, -5.0]], yaw_rad=[math.radians(170.0)])
    run(b, [[0.0, 0.0, 0.0]], 0.5, yaw_sp=np.array([math.radians(-170.0)]))
    # shortest way is +20 degrees through 180, at most 45 deg/s
    assert b.yaw_rate_rad_s[0] >= 0.0
    run(b, [[0.0, 0.0, 0.0]], 3.0, yaw_sp=np.array([math.radians(-170.0)]))
    assert float(wrap_pi(b.yaw_rad[0] - math.radians(-170.0))) == pytest.approx(0.0, abs=1e-3)


def test_yaw_rate_setpoint_and_limit():
    b = MulticopterBatch([[0.0, 0.0, -5.0]])
    run(b, [[0.0, 0.0, 0.0]], 1.0, yaw_rate=np.array([10.0]))
    assert b.yaw_rate_rad_s[0] == pytest.approx(LIM.yaw_rate_max_rad_s)


def test_tilt_matches_acceleration():
    b = MulticopterBatch([[0.0, 0.0, -5.0]])
    run(b, [[10.0, 0.0, 0.0]], 0.2)
    roll, pitch = b.roll_pitch_rad()
    assert pitch[0] == pytest.approx(-math.atan2(LIM.accel_xy_m_s2, GRAVITY_M_S2), rel=0.05)
    assert roll[0] == pytest.approx(0.0, abs=1e-9)


def test_quaternion_of_pure_yaw_and_unit_norm():
    q = euler_to_quaternion([0.0, 0.3], [0.0, -0.2], [math.pi / 2, 1.0])
    np.testing.assert_allclose(q[0], [math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)], atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0)


def test_velocity_to_reach_brakes_and_arrives():
    b = MulticopterBatch([[0.0, 0.0, -5.0]])
    target = np.array([[30.0, -10.0, -15.0]])
    for _ in range(3000):
        b.step(velocity_to_reach(b.pos_ned_m, target, LIM), NAN2[:1], NAN2[:1], np.array([True]),
               limits=LIM, dt_s=0.01)
    np.testing.assert_allclose(b.pos_ned_m, target, atol=0.05)
    assert np.abs(b.vel_ned_m_s).max() < 0.05


def test_stopping_point_matches_braking_distance():
    pos = np.zeros((1, 3))
    vel = np.array([[6.0, 0.0, 1.0]])
    stop = stopping_point_ned_m(pos, vel, LIM)
    assert stop[0, 0] == pytest.approx(36.0 / (2 * LIM.accel_xy_m_s2))
    assert stop[0, 2] == pytest.approx(1.0 / (2 * LIM.accel_up_m_s2))


def test_rejects_bad_shapes_and_dt():
    with pytest.raises(ValueError, match="shape"):
        MulticopterBatch([1.0, 2.0, 3.0])
    b = MulticopterBatch([[0.0, 0.0, 0.0]])
    with pytest.raises(ValueError, match="dt_s"):
        b.step(np.zeros((1, 3)), NAN2[:1], NAN2[:1], np.array([True]), limits=LIM, dt_s=0.0)
