"""Point-mass multicopter dynamics for N vehicles, batched in numpy.

Frame and units: local NED metres (north, east, down), velocities in m/s, yaw in radians
clockwise from north, time in seconds. The ground is the plane ``down = ground_down_m``
(0 by default: world z = 0). No I/O, no clock: :meth:`MulticopterBatch.step` advances by
the ``dt_s`` it is given.

Model, per vehicle, what a PX4 multicopter's velocity controller makes of a setpoint:

- the velocity setpoint is limited to the horizontal and vertical speed limits;
- the velocity follows it as a first-order lag (time constant ``velocity_tau_s``) whose
  acceleration is limited horizontally (norm) and vertically (up and down separately);
- yaw turns toward the yaw setpoint, or at the yaw-rate setpoint, at most ``yaw_rate_max``;
- roll and pitch are those that tilt the thrust to produce the acceleration;
- a vehicle whose motors are off falls (gravity, horizontal drag) and a vehicle at the
  ground cannot go below it; touching the ground stops horizontal motion unless climbing.

Arrays are ``(N, 3)`` for vectors and ``(N,)`` for scalars; limits may be floats or
``(N,)`` arrays (per-vehicle parameters).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

GRAVITY_M_S2 = 9.80665

FloatOrArray = float | NDArray[np.float64]


@dataclass(frozen=True)
class MulticopterLimits:
    """Controller limits (PX4 parameter defaults in brackets).

    speed_xy_m_s [MPC_XY_VEL_MAX 12], speed_up_m_s [MPC_Z_VEL_MAX_UP 3],
    speed_down_m_s [MPC_Z_VEL_MAX_DN 1.5], accel_xy_m_s2 [MPC_ACC_HOR 3],
    accel_up_m_s2 [MPC_ACC_UP_MAX 4], accel_down_m_s2 [MPC_ACC_DOWN_MAX 3],
    yaw_rate_max_rad_s [MPC_YAWRAUTO_MAX 45 deg/s].
    """

    speed_xy_m_s: FloatOrArray = 12.0
    speed_up_m_s: FloatOrArray = 3.0
    speed_down_m_s: FloatOrArray = 1.5
    accel_xy_m_s2: FloatOrArray = 3.0
    accel_up_m_s2: FloatOrArray = 4.0
    accel_down_m_s2: FloatOrArray = 3.0
    yaw_rate_max_rad_s: FloatOrArray = 0.7853981633974483  # 45 deg/s
    velocity_tau_s: float = 0.15
    yaw_tau_s: float = 0.3
    ground_down_m: float = 0.0


def wrap_pi(angle_rad: ArrayLike) -> NDArray[np.float64]:
    """Angles wrapped into [-pi, pi)."""
    a = np.asarray(angle_rad, dtype=np.float64)
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def _limit_norm_xy(vec: NDArray[np.float64], limit: FloatOrArray) -> None:
    """Scale the first two columns of ``vec`` (N, 3) in place so their norm <= limit."""
    norm = np.hypot(vec[:, 0], vec[:, 1])
    scale = np.minimum(1.0, np.asarray(limit) / np.maximum(norm, 1e-12))
    vec[:, 0] *= scale
    vec[:, 1] *= scale


class MulticopterBatch:
    """State of N point-mass multicopters.

    pos_ned_m, vel_ned_m_s, accel_ned_m_s2: (N, 3); yaw_rad, yaw_rate_rad_s: (N,);
    on_ground: (N,) bool, true while touching the ground.
    """

    def __init__(self, pos_ned_m: ArrayLike, yaw_rad: ArrayLike | None = None) -> None:
        pos = np.array(pos_ned_m, dtype=np.float64)
        if pos.ndim != 2 or pos.shape[1] != 3:
            raise ValueError(f"pos_ned_m must have shape (N, 3), got {pos.shape}")
        n = pos.shape[0]
        self.pos_ned_m = pos
        self.vel_ned_m_s = np.zeros((n, 3))
        self.accel_ned_m_s2 = np.zeros((n, 3))
        self.yaw_rad = np.zeros(n) if yaw_rad is None else np.array(yaw_rad, dtype=np.float64).reshape(n)
        self.yaw_rate_rad_s = np.zeros(n)
        self.on_ground = np.zeros(n, dtype=bool)

    @property
    def n(self) -> int:
        return self.pos_ned_m.shape[0]

    def step(self, vel_sp_ned_m_s: NDArray[np.float64], yaw_sp_rad: NDArray[np.float64],
             yaw_rate_sp_rad_s: NDArray[np.float64], motors_on: NDArray[np.bool_], *,
             limits: MulticopterLimits, dt_s: float) -> None:
        """Advance every vehicle by ``dt_s`` seconds.

        vel_sp_ned_m_s: (N, 3) velocity setpoint, m/s NED. yaw_sp_rad: (N,) yaw setpoint, NaN
        for none; yaw_rate_sp_rad_s: (N,) used where yaw_sp is NaN (NaN: keep yaw).
        motors_on: (N,) bool; vehicles with motors off fall and ignore setpoints.
        Sub-steps keep each integration step below half the velocity time constant.
        """
        if dt_s <= 0:
            raise ValueError(f"dt_s must be > 0, got {dt_s}")
        n_sub = max(1, math.ceil(dt_s / (0.5 * limits.velocity_tau_s)))
        h = dt_s / n_sub
        sp = np.array(vel_sp_ned_m_s, dtype=np.float64)
        _limit_norm_xy(sp, limits.speed_xy_m_s)
        sp[:, 2] = np.clip(sp[:, 2], -np.asarray(limits.speed_up_m_s), limits.speed_down_m_s)
        for _ in range(n_sub):
            self._step_translation(sp, motors_on, limits, h)
        self._step_yaw(yaw_sp_rad, yaw_rate_sp_rad_s, motors_on, limits, dt_s)

    def _step_translation(self, sp: NDArray[np.float64], motors_on: NDArray[np.bool_],
                          limits: MulticopterLimits, h: float) -> None:
        accel = (sp - self.vel_ned_m_s) / limits.velocity_tau_s
        _limit_norm_xy(accel, limits.accel_xy_m_s2)
        accel[:, 2] = np.clip(accel[:, 2], -np.asarray(limits.accel_up_m_s2), limits.accel_down_m_s2)
        off = ~motors_on
        if off.any():
            accel[off, 0:2] = -self.vel_ned_m_s[off, 0:2]  # drag, 1 s time constant
            accel[off, 2] = GRAVITY_M_S2
        vel_new = self.vel_ned_m_s + accel * h
        self.pos_ned_m += 0.5 * (self.vel_ned_m_s + vel_new) * h
        self.vel_ned_m_s = vel_new
        self.accel_ned_m_s2 = accel
        ground = self.pos_ned_m[:, 2] >= limits.ground_down_m
        if ground.any():
            self.pos_ned_m[ground, 2] = limits.ground_down_m
            self.vel_ned_m_s[ground, 2] = np.minimum(self.vel_ned_m_s[ground, 2], 0.0)
            self.accel_ned_m_s2[ground, 2] = np.minimum(self.accel_ned_m_s2[ground, 2], 0.0)
            resting = ground & ((sp[:, 2] >= 0.0) | off)
            self.vel_ned_m_s[resting, 0:2] = 0.0
            self.accel_ned_m_s2[resting, 0:2] = 0.0
        self.on_ground = ground

    def _step_yaw(self, yaw_sp_rad: NDArray[np.float64], yaw_rate_sp_rad_s: NDArray[np.float64],
                  motors_on: NDArray[np.bool_], limits: MulticopterLimits, dt_s: float) -> None:
        yaw_sp = np.asarray(yaw_sp_rad, dtype=np.float64)
        rate_sp = np.asarray(yaw_rate_sp_rad_s, dtype=np.float64)
        has_yaw = np.isfinite(yaw_sp)
        rate = np.where(np.isfinite(rate_sp), rate_sp, 0.0)
        if has_yaw.any():
            err = wrap_pi(np.where(has_yaw, yaw_sp, 0.0) - self.yaw_rad)
            rate = np.where(has_yaw, err / max(limits.yaw_tau_s, dt_s), rate)
        rate_max = np.asarray(limits.yaw_rate_max_rad_s)
        rate = np.clip(rate, -rate_max, rate_max)
        rate = np.where(motors_on, rate, 0.0)
        self.yaw_rate_rad_s = rate
        self.yaw_rad = wrap_pi(self.yaw_rad + rate * dt_s)

    def roll_pitch_rad(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Roll and pitch (N,) that tilt the thrust to make the current acceleration."""
        a = self.accel_ned_m_s2
        cy, sy = np.cos(self.yaw_rad), np.sin(self.yaw_rad)
        a_fwd = a[:, 0] * cy + a[:, 1] * sy
        a_right = -a[:, 0] * sy + a[:, 1] * cy
        lift = np.maximum(GRAVITY_M_S2 - a[:, 2], 0.1)
        pitch = -np.arctan2(a_fwd, lift)
        roll = np.arctan2(a_right * np.cos(pitch), lift)
        return roll, pitch


def euler_to_quaternion(roll_rad: ArrayLike, pitch_rad: ArrayLike, yaw_rad: ArrayLike) -> NDArray[np.float64]:
    """ZYX Euler angles (N,) -> quaternions (N, 4) as (w, x, y, z), body FRD to NED."""
    hr, hp, hy = (0.5 * np.asarray(v, dtype=np.float64) for v in (roll_rad, pitch_rad, yaw_rad))
    cr, sr, cp, sp, cy, sy = np.cos(hr), np.sin(hr), np.cos(hp), np.sin(hp), np.cos(hy), np.sin(hy)
    return np.stack((cr * cp * cy + sr * sp * sy,
                     sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy,
                     cr * cp * sy - sr * sp * cy), axis=-1)


def velocity_to_reach(pos_ned_m: NDArray[np.float64], target_ned_m: NDArray[np.float64],
                      limits: MulticopterLimits, gain_1_s: float = 1.0) -> NDArray[np.float64]:
    """Velocity setpoints (N, 3) that fly each vehicle to its target and stop there.

    Horizontal and vertical parts separately: speed = min(limit, gain * distance,
    sqrt(2 * accel * distance)), so the vehicle brakes within its acceleration limit.
    """
    err = np.asarray(target_ned_m, dtype=np.float64) - pos_ned_m
    out = np.zeros_like(err)
    dist_xy = np.hypot(err[:, 0], err[:, 1])
    speed_xy = np.minimum(np.minimum(np.asarray(limits.speed_xy_m_s), gain_1_s * dist_xy),
                          np.sqrt(2.0 * 0.8 * np.asarray(limits.accel_xy_m_s2) * dist_xy))
    scale = speed_xy / np.maximum(dist_xy, 1e-9)
    out[:, 0] = err[:, 0] * scale
    out[:, 1] = err[:, 1] * scale
    dist_z = np.abs(err[:, 2])
    going_down = err[:, 2] > 0
    speed_lim = np.where(going_down, limits.speed_down_m_s, limits.speed_up_m_s)
    accel_lim = np.where(going_down, limits.accel_up_m_s2, limits.accel_down_m_s2)  # braking accel
    speed_z = np.minimum(np.minimum(speed_lim, gain_1_s * dist_z), np.sqrt(2.0 * 0.8 * accel_lim * dist_z))
    out[:, 2] = np.sign(err[:, 2]) * speed_z
    return out


def stopping_point_ned_m(pos_ned_m: NDArray[np.float64], vel_ned_m_s: NDArray[np.float64],
                         limits: MulticopterLimits) -> NDArray[np.float64]:
    """Where each vehicle (N, 3) comes to rest braking at its acceleration limits."""
    v = np.asarray(vel_ned_m_s, dtype=np.float64)
    out = np.array(pos_ned_m, dtype=np.float64)
    speed_xy = np.hypot(v[:, 0], v[:, 1])
    brake_xy = speed_xy / (2.0 * np.asarray(limits.accel_xy_m_s2))
    out[:, 0] += v[:, 0] * brake_xy
    out[:, 1] += v[:, 1] * brake_xy
    brake_z = np.where(v[:, 2] > 0, limits.accel_up_m_s2, limits.accel_down_m_s2)
    out[:, 2] += v[:, 2] * np.abs(v[:, 2]) / (2.0 * brake_z)
    return out
