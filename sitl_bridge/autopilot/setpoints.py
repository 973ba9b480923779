"""Offboard setpoints from SET_POSITION_TARGET_LOCAL_NED, validated as PX4 would need them.

type_mask bits (POSITION_TARGET_TYPEMASK) say which fields are ignored: 1, 2, 4 position x,
y, z; 8, 16, 32 velocity; 64, 128, 256 acceleration; 1024 yaw; 2048 yaw rate. Per axis a
used position wins over a used velocity. Frames: LOCAL_NED (1) as given; LOCAL_OFFSET_NED
(7) positions relative to the vehicle; BODY_NED (8), BODY_OFFSET_NED (9) and BODY_FRD (12)
rotate velocity (and position offsets) by the current yaw, as PX4 does.

A setpoint with a used field that is NaN, infinite or out of range, an unsupported frame,
or nothing usable is refused with a reason; the caller counts it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

NAN = math.nan
IGNORE_POS = (1, 2, 4)
IGNORE_VEL = (8, 16, 32)
IGNORE_ACC = (64, 128, 256)
IGNORE_YAW = 1024
IGNORE_YAW_RATE = 2048

MAX_POSITION_M = 100_000.0
MAX_SPEED_M_S = 100.0
MAX_YAW_RAD = 4.0 * math.pi
MAX_YAW_RATE_RAD_S = 20.0

_LOCAL = {mavlink.MAV_FRAME_LOCAL_NED}
_LOCAL_OFFSET = {mavlink.MAV_FRAME_LOCAL_OFFSET_NED}
_BODY = {mavlink.MAV_FRAME_BODY_NED, mavlink.MAV_FRAME_BODY_OFFSET_NED, mavlink.MAV_FRAME_BODY_FRD}


@dataclass(frozen=True)
class OffboardSetpoint:
    """Per-axis targets in local NED: position (m) where used, else velocity (m/s); NaN
    marks an axis that is neither (held at zero velocity). yaw_rad / yaw_rate_rad_s NaN
    when unused."""

    pos_ned_m: tuple[float, float, float]
    vel_ned_m_s: tuple[float, float, float]
    yaw_rad: float
    yaw_rate_rad_s: float


class SetpointRejectedError(ValueError):
    """The setpoint cannot be used; the message says why."""


def _check(value: float, limit: float, name: str) -> float:
    if not math.isfinite(value):
        raise SetpointRejectedError(f"{name} is not finite ({value!r})")
    if abs(value) > limit:
        raise SetpointRejectedError(f"{name}={value!r} out of range (|{name}| <= {limit})")
    return float(value)


def parse_local_ned(msg: mavlink.MAVLink_set_position_target_local_ned_message,
                    pos_ned_m: tuple[float, float, float], yaw_rad: float) -> OffboardSetpoint:
    """The setpoint a SET_POSITION_TARGET_LOCAL_NED asks for, given the vehicle's current
    position (m, NED) and yaw (rad). Raises SetpointRejectedError."""
    frame, mask = msg.coordinate_frame, msg.type_mask
    if frame not in _LOCAL and frame not in _LOCAL_OFFSET and frame not in _BODY:
        raise SetpointRejectedError(f"coordinate_frame {frame} is not supported")
    use_pos = [not mask & bit for bit in IGNORE_POS]
    use_vel = [not mask & bit for bit in IGNORE_VEL]
    raw_pos = [_check(v, MAX_POSITION_M, n) if u else 0.0
               for v, n, u in zip((msg.x, msg.y, msg.z), "xyz", use_pos, strict=True)]
    raw_vel = [_check(v, MAX_SPEED_M_S, n) if u else 0.0
               for v, n, u in zip((msg.vx, msg.vy, msg.vz), ("vx", "vy", "vz"), use_vel, strict=True)]
    for value, name, bit in zip((msg.afx, msg.afy, msg.afz), ("afx", "afy", "afz"), IGNORE_ACC, strict=True):
        if not mask & bit:
            _check(value, 1000.0, name)
    yaw = _check(msg.yaw, MAX_YAW_RAD, "yaw") if not mask & IGNORE_YAW else NAN
    yaw_rate = _check(msg.yaw_rate, MAX_YAW_RATE_RAD_S, "yaw_rate") if not mask & IGNORE_YAW_RATE else NAN
    if not any(use_pos) and not any(use_vel) and math.isnan(yaw) and math.isnan(yaw_rate):
        raise SetpointRejectedError(f"type_mask {mask} leaves nothing this autopilot can follow")
    if frame in _BODY:
        c, s = math.cos(yaw_rad), math.sin(yaw_rad)
        raw_vel[0], raw_vel[1] = c * raw_vel[0] - s * raw_vel[1], s * raw_vel[0] + c * raw_vel[1]
        raw_pos[0], raw_pos[1] = c * raw_pos[0] - s * raw_pos[1], s * raw_pos[0] + c * raw_pos[1]
        if not math.isnan(yaw):
            yaw += yaw_rad
    if frame in _BODY or frame in _LOCAL_OFFSET:
        raw_pos = [p + cur for p, cur in zip(raw_pos, pos_ned_m, strict=True)]
    pos = tuple(p if u else NAN for p, u in zip(raw_pos, use_pos, strict=True))
    vel = tuple(v if (u and not up) else NAN for v, u, up in zip(raw_vel, use_vel, use_pos, strict=True))
    return OffboardSetpoint(pos, vel, yaw, yaw_rate)  # type: ignore[arg-type]
