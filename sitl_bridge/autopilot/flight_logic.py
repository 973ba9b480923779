"""Per-tick flight logic of the autopilot: air/ground detection, auto-disarm, failsafes and
what each mode flies (PX4 semantics; scalar Python, no I/O).

- Hold (AUTO_LOITER): stop at the braking point (inside the fence) and stay there.
- Takeoff: climb at MPC_TKO_SPEED to the takeoff altitude, then Hold.
- Land: descend (MPC_Z_VEL_MAX_DN, then MPC_LAND_SPEED below MPC_LAND_ALT2) in place.
- Return: climb to RTL_RETURN_ALT, fly home at that altitude, land there.
- Offboard: follow the last setpoint; COM_OF_LOSS_T without one switches to Hold.
- Mission: the uploaded mission, item by item (:mod:`.mission_flight`).
- Geofence: the scenario box (the server clamps to it), GF_MAX_HOR_DIST / GF_MAX_VER_DIST
  around home and the fence a client uploaded (:mod:`.geofence`); a breach is GF_ACTION.
- Auto-disarm: COM_DISARM_LAND after landing, COM_DISARM_PRFLT after arming without
  taking off (PX4 ``Commander``).
- A failed vehicle (:mod:`.vehicle_failure`): motors off whatever the mode, disarmed once it
  is on the ground; no failsafe or fence acts on it any more.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import common as mavlink

from sitl_bridge.autopilot.kinematics import Guidance, Kinematics
from sitl_bridge.autopilot.modes import FlightMode
from sitl_bridge.autopilot.vehicle_failure import failed_guidance

if TYPE_CHECKING:
    from sitl_bridge.autopilot.autopilot import Autopilot

NAN = math.nan
NAN3 = (NAN, NAN, NAN)
#: A vehicle counts as airborne once this high above the ground, m.
AIRBORNE_HEIGHT_M = 0.3
#: Takeoff and RTL phases end within this distance of their target, m.
ARRIVAL_TOLERANCE_M = 0.3
#: Braking accelerations used for the Hold point, m/s^2 (PX4 MPC_ACC_UP_MAX / DOWN_MAX).
ACCEL_UP_M_S2, ACCEL_DOWN_M_S2 = 4.0, 3.0


def update(ap: Autopilot, kin: Kinematics, now_s: float) -> Guidance:
    """One tick of vehicle ``ap`` with kinematics ``kin`` at ``now_s``: the guidance."""
    s = ap.state
    s.last_kin = kin
    _track_air_ground(ap, kin, now_s)
    if s.failed:
        if s.armed and not s.airborne:
            ap.disarm(now_s, force=True, reason="vehicle failure")
        return failed_guidance()
    _auto_disarm(ap, now_s)
    if s.mode == FlightMode.OFFBOARD and not ap.offboard_signal_ok(now_s):
        ap.statustext(mavlink.MAV_SEVERITY_CRITICAL, "Failsafe: offboard signal lost, Hold")
        ap.set_mode(FlightMode.HOLD, now_s)
    _check_distance_fence(ap, kin, now_s)
    if not s.armed:
        return Guidance(NAN3, (0.0, 0.0, 0.0), NAN, NAN, 0.0, 0.0, 0.0, False)
    if s.mode == FlightMode.TAKEOFF:
        return _takeoff(ap, kin, now_s)
    if s.mode == FlightMode.LAND:
        return land(ap, kin, s.land_xy_ned_m)
    if s.mode == FlightMode.RTL:
        return rtl(ap, kin)
    if s.mode == FlightMode.MISSION:
        from sitl_bridge.autopilot import mission_flight  # imports this module

        return mission_flight.update(ap, kin, now_s)
    if s.mode == FlightMode.OFFBOARD and s.setpoint is not None:
        sp = s.setpoint
        return guidance(ap, sp.pos_ned_m, sp.vel_ned_m_s, sp.yaw_rad, sp.yaw_rate_rad_s)
    return hold(ap, kin)


def guidance(ap: Autopilot, target: tuple[float, float, float], vel: tuple[float, float, float],
              yaw: float = NAN, yaw_rate: float = NAN, cap_up: float | None = None) -> Guidance:
    p = ap.params
    up = p["MPC_Z_VEL_MAX_UP"] if cap_up is None else cap_up
    return Guidance(target, vel, yaw, yaw_rate, p["MPC_XY_VEL_MAX"], up, p["MPC_Z_VEL_MAX_DN"], True)


def _track_air_ground(ap: Autopilot, kin: Kinematics, now_s: float) -> None:
    s = ap.state
    height_m = -kin.pos_ned_m[2]
    if kin.on_ground:
        if s.airborne:
            s.airborne = False
            s.landed_since_s = now_s
            if s.armed:
                ap.statustext(mavlink.MAV_SEVERITY_INFO, "Landing detected")
    elif height_m > AIRBORNE_HEIGHT_M and not s.airborne:
        s.airborne = True
        if s.armed:
            s.was_airborne = True


def _auto_disarm(ap: Autopilot, now_s: float) -> None:
    """PX4's auto-disarm (``src/modules/commander/Commander.cpp``, the ``_auto_disarm_landed``
    hysteresis): COM_DISARM_LAND seconds landed after a takeoff since arming, else
    COM_DISARM_PRFLT seconds since arming without one (<= 0 off). A takeoff command switches
    to Takeoff and climbs at once, so it never waits on the pad for this timer."""
    s, p = ap.state, ap.params
    if not s.armed or s.airborne:
        return
    if s.was_airborne:
        delay = p["COM_DISARM_LAND"]
        since = s.landed_since_s if s.landed_since_s is not None else now_s
        if delay >= 0 and now_s - since >= delay:
            ap.disarm(now_s, reason="landed")
    else:
        delay = p["COM_DISARM_PRFLT"]
        if delay > 0 and now_s - s.armed_at_s >= delay:
            ap.disarm(now_s, reason="no takeoff")


def _check_distance_fence(ap: Autopilot, kin: Kinematics, now_s: float) -> None:
    p, home = ap.params, ap.config.home_ned_m
    max_hor, max_ver = p["GF_MAX_HOR_DIST"], p["GF_MAX_VER_DIST"]
    if max_hor > 0 and math.hypot(kin.pos_ned_m[0] - home[0], kin.pos_ned_m[1] - home[1]) > max_hor:
        ap.fence_breach(now_s, "max horizontal distance")
    if max_ver > 0 and home[2] - kin.pos_ned_m[2] > max_ver:
        ap.fence_breach(now_s, "max altitude")
    if ap.geofence:
        why = ap.geofence.violation(kin.pos_ned_m[0], kin.pos_ned_m[1])
        if why is not None:
            ap.fence_breach(now_s, why)


def stopping_point(ap: Autopilot, kin: Kinematics) -> tuple[float, float, float]:
    """Where braking at the acceleration limits brings the vehicle to rest (scalar form of
    :func:`sim.vehicle.stopping_point_ned_m`)."""
    (n, e, d), (vn, ve, vd) = kin.pos_ned_m, kin.vel_ned_m_s
    brake_xy = math.hypot(vn, ve) / (2.0 * ap.params["MPC_ACC_HOR"])
    brake_z = ACCEL_UP_M_S2 if vd > 0 else ACCEL_DOWN_M_S2
    return n + vn * brake_xy, e + ve * brake_xy, d + vd * abs(vd) / (2.0 * brake_z)


def hold(ap: Autopilot, kin: Kinematics) -> Guidance:
    s = ap.state
    if s.hold_ned_m is None:
        point = stopping_point(ap, kin) if s.airborne else kin.pos_ned_m
        s.hold_ned_m = ap.clamp_to_fence(point)
        if math.isnan(s.hold_yaw_rad):
            s.hold_yaw_rad = kin.yaw_rad
    if not s.airborne:
        return guidance(ap, NAN3, (0.0, 0.0, 0.0), s.hold_yaw_rad)
    return guidance(ap, s.hold_ned_m, NAN3, s.hold_yaw_rad)


def _takeoff(ap: Autopilot, kin: Kinematics, now_s: float) -> Guidance:
    s = ap.state
    target = s.takeoff_target_ned_m or kin.pos_ned_m
    if s.airborne and abs(kin.pos_ned_m[2] - target[2]) < ARRIVAL_TOLERANCE_M:
        s.mode, s.hold_ned_m, s.hold_yaw_rad = FlightMode.HOLD, target, kin.yaw_rad
        return hold(ap, kin)
    yaw = s.hold_yaw_rad if math.isfinite(s.hold_yaw_rad) else kin.yaw_rad
    return guidance(ap, target, NAN3, yaw, cap_up=ap.params["MPC_TKO_SPEED"])


def land(ap: Autopilot, kin: Kinematics, xy: tuple[float, float] | None) -> Guidance:
    p = ap.params
    n, e = xy if xy is not None else kin.pos_ned_m[:2]
    height_m = -kin.pos_ned_m[2]
    speed = p["MPC_Z_VEL_MAX_DN"] if height_m > p["MPC_LAND_ALT2"] else p["MPC_LAND_SPEED"]
    return guidance(ap, (n, e, NAN), (NAN, NAN, speed), ap.state.hold_yaw_rad)


def rtl(ap: Autopilot, kin: Kinematics) -> Guidance:
    s, home = ap.state, ap.config.home_ned_m
    if not s.airborne and s.rtl_phase != "land":
        return guidance(ap, NAN3, (0.0, 0.0, 0.0))
    return_down = min(kin.pos_ned_m[2], home[2] - ap.params["RTL_RETURN_ALT"])
    if s.rtl_target_ned_m is None:
        s.rtl_target_ned_m = ap.clamp_to_fence((kin.pos_ned_m[0], kin.pos_ned_m[1], return_down))
        s.hold_yaw_rad = kin.yaw_rad
    target = s.rtl_target_ned_m
    if s.rtl_phase == "climb":
        if abs(kin.pos_ned_m[2] - target[2]) < ARRIVAL_TOLERANCE_M:
            s.rtl_phase = "return"
            s.rtl_target_ned_m = ap.clamp_to_fence((home[0], home[1], target[2]))
        return guidance(ap, target, NAN3, s.hold_yaw_rad)
    if s.rtl_phase == "return":
        dist = math.hypot(kin.pos_ned_m[0] - target[0], kin.pos_ned_m[1] - target[1])
        if dist < ARRIVAL_TOLERANCE_M and math.hypot(*kin.vel_ned_m_s[:2]) < 0.3:
            s.rtl_phase = "land"
        return guidance(ap, target, NAN3, s.hold_yaw_rad)
    return land(ap, kin, (target[0], target[1]))
