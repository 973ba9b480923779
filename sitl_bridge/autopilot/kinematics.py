"""What the autopilot reads from the vehicle and what it asks the controller to fly."""

from __future__ import annotations

from typing import NamedTuple


class Kinematics(NamedTuple):
    """The vehicle's state as the autopilot reads it: local NED m, m/s, rad."""

    pos_ned_m: tuple[float, float, float]
    vel_ned_m_s: tuple[float, float, float]
    yaw_rad: float
    on_ground: bool


class Guidance(NamedTuple):
    """What the controller flies this tick. Per axis a finite target (m, NED) means
    position control, else the velocity (m/s, NaN = 0). Caps limit the speeds (m/s);
    ``motors_on`` False lets the vehicle fall (or rest on the ground)."""

    target_ned_m: tuple[float, float, float]
    vel_ned_m_s: tuple[float, float, float]
    yaw_rad: float
    yaw_rate_rad_s: float
    cap_xy_m_s: float
    cap_up_m_s: float
    cap_down_m_s: float
    motors_on: bool
