"""Build the telemetry messages of a vehicle from the simulation's state.

:class:`TelemetrySnapshot` converts the whole batch once per tick with numpy (geodetic
position, scaled integers, attitude and quaternion) into plain lists; a vehicle's
:class:`MessageBuilder` then fills pymavlink messages from its row. Units follow the
MAVLink definitions (degE7, mm, cm/s, cdeg, rad, ms).
"""

from __future__ import annotations

import math

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from sim.geo import GeoOrigin
from sim.vehicle import MulticopterBatch, euler_to_quaternion
from sitl_bridge.autopilot import telemetry as tm
from sitl_bridge.autopilot.autopilot import Autopilot
from sitl_bridge.autopilot.mode_wire import custom_mode_of

SENSORS_PRESENT = (mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
                   | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
                   | mavlink.MAV_SYS_STATUS_SENSOR_GPS | mavlink.MAV_SYS_STATUS_GEOFENCE)
SENSORS_HEALTHY_BOOT = SENSORS_PRESENT & ~mavlink.MAV_SYS_STATUS_SENSOR_GPS
BASE_MODE_FLAGS = (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_AUTO_ENABLED
                   | mavlink.MAV_MODE_FLAG_GUIDED_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED)
CELL_COUNT, CELL_FULL_V, CELL_EMPTY_V = 4, 4.15, 3.5
UINT16_MAX, INT16_MAX = 65535, 32767


#: The 50 Hz streams, encoded for the whole fleet at once: numpy records laid out exactly
#: as pymavlink's payload structs (little-endian, wire order, no padding).
HOT_DTYPES: dict[int, np.dtype] = {
    tm.GLOBAL_POSITION_INT: np.dtype([("t", "<u4"), ("lat", "<i4"), ("lon", "<i4"), ("alt", "<i4"),
                                      ("rel", "<i4"), ("vx", "<i2"), ("vy", "<i2"), ("vz", "<i2"), ("hdg", "<u2")]),
    tm.LOCAL_POSITION_NED: np.dtype([("t", "<u4"), ("p", "<f4", (3,)), ("v", "<f4", (3,))]),
    tm.ATTITUDE: np.dtype([("t", "<u4"), ("rpy", "<f4", (3,)), ("rates", "<f4", (3,))]),
    tm.ATTITUDE_QUATERNION: np.dtype([("t", "<u4"), ("q", "<f4", (4,)), ("rates", "<f4", (3,)),
                                      ("offset", "<f4", (4,))]),
}
HOT_CLASSES = {msgid: mavlink.mavlink_map[msgid] for msgid in HOT_DTYPES}


class TelemetrySnapshot:
    """The batch at one tick, converted for encoding: lists indexed by vehicle, and the
    payloads of the 50 Hz streams for all vehicles (:meth:`payload`). ``local_origins_ned_m``
    ((n, 3) world NED m, default all zero) moves each vehicle's LOCAL_POSITION_NED into its own
    local frame; the geodetic position is the world's."""

    def __init__(self, batch: MulticopterBatch, origin: GeoOrigin, now_s: float = 0.0,
                 local_origins_ned_m: np.ndarray | None = None) -> None:
        pos, vel = batch.pos_ned_m, batch.vel_ned_m_s
        geo = origin.ned_to_geodetic(pos)
        local = pos if local_origins_ned_m is None else pos - local_origins_ned_m
        roll, pitch = batch.roll_pitch_rad()
        yaw = batch.yaw_rad
        quat = euler_to_quaternion(roll, pitch, yaw)
        self._n, self._boot_ms = pos.shape[0], int(now_s * 1000.0) & 0xFFFFFFFF
        self._arrays = {"pos": local, "vel": vel, "rpy": np.stack((roll, pitch, yaw), axis=1),
                        "yawspeed": batch.yaw_rate_rad_s, "q": quat}
        self._blobs: dict[int, bytes] = {}
        lat_e7, lon_e7 = np.rint(geo[:, 0] * 1e7).astype(np.int64), np.rint(geo[:, 1] * 1e7).astype(np.int64)
        alt_mm, rel_alt_mm = np.rint(geo[:, 2] * 1e3).astype(np.int64), np.rint(-pos[:, 2] * 1e3).astype(np.int64)
        vel_cm = np.clip(np.rint(vel * 100.0), -32768, 32767).astype(np.int64)
        hdg_cdeg = np.rint(np.degrees(yaw) * 100.0).astype(np.int64) % 36000
        self._ints = {"lat": lat_e7, "lon": lon_e7, "alt": alt_mm, "rel": rel_alt_mm, "vel_cm": vel_cm,
                      "hdg": hdg_cdeg}
        self.lat_e7, self.lon_e7, self.alt_mm = lat_e7.tolist(), lon_e7.tolist(), alt_mm.tolist()
        self.rel_alt_mm = rel_alt_mm.tolist()
        self.vx_cm, self.vy_cm, self.vz_cm = (vel_cm[:, k].tolist() for k in range(3))
        self.hdg_cdeg = hdg_cdeg.tolist()
        self.ground_speed_m_s = np.hypot(vel[:, 0], vel[:, 1]).tolist()
        self.x, self.y, self.z = (local[:, k].tolist() for k in range(3))
        self.vx, self.vy, self.vz = (vel[:, k].tolist() for k in range(3))
        self.roll, self.pitch, self.yaw = roll.tolist(), pitch.tolist(), yaw.tolist()
        self.yawspeed = batch.yaw_rate_rad_s.tolist()
        self.q = quat.tolist()

    def payload(self, msgid: int, i: int) -> bytes:
        """Vehicle i's payload of hot stream ``msgid`` (full length, as pymavlink packs it)."""
        blob = self._blobs.get(msgid)
        if blob is None:
            blob = self._blobs[msgid] = self._encode_all(msgid)
        size = HOT_DTYPES[msgid].itemsize
        return blob[i * size:(i + 1) * size]

    def _encode_all(self, msgid: int) -> bytes:
        rec = np.zeros(self._n, dtype=HOT_DTYPES[msgid])
        rec["t"] = self._boot_ms
        a, ints = self._arrays, self._ints
        if msgid == tm.GLOBAL_POSITION_INT:
            for name in ("lat", "lon", "alt", "rel", "hdg"):
                rec[name] = ints[name]
            rec["vx"], rec["vy"], rec["vz"] = ints["vel_cm"][:, 0], ints["vel_cm"][:, 1], ints["vel_cm"][:, 2]
        elif msgid == tm.LOCAL_POSITION_NED:
            rec["p"], rec["v"] = a["pos"], a["vel"]
        elif msgid == tm.ATTITUDE:
            rec["rpy"] = a["rpy"]
            rec["rates"][:, 2] = a["yawspeed"]
        else:
            rec["q"] = a["q"]
            rec["rates"][:, 2] = a["yawspeed"]
        return rec.tobytes()


class MessageBuilder:
    """Builds one vehicle's messages; ``unix_time_us`` gives the wall-clock time for
    SYSTEM_TIME and ``battery_pct`` the remaining charge (set by the server)."""

    def __init__(self, ap: Autopilot, index: int, origin: GeoOrigin) -> None:
        self.ap, self.i, self.origin = ap, index, origin
        self.battery_pct = 100.0
        self.unix_time_us = 0
        self._home_geo = origin.ned_to_geodetic_scalar(*ap.config.home_ned_m)
        self._uid = 0x5357_4152_0000_0000 | ap.config.sysid
        self._builders = {
            tm.HEARTBEAT: self.heartbeat, tm.SYS_STATUS: self.sys_status, tm.SYSTEM_TIME: self.system_time,
            tm.GPS_RAW_INT: self.gps_raw_int, tm.ATTITUDE: self.attitude,
            tm.ATTITUDE_QUATERNION: self.attitude_quaternion, tm.LOCAL_POSITION_NED: self.local_position_ned,
            tm.GLOBAL_POSITION_INT: self.global_position_int, tm.VFR_HUD: self.vfr_hud,
            tm.BATTERY_STATUS: self.battery_status, tm.HOME_POSITION: self.home_position,
            tm.EXTENDED_SYS_STATE: self.extended_sys_state, tm.GPS_GLOBAL_ORIGIN: self.gps_global_origin,
            mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION: self.autopilot_version,
        }

    def can_build(self, msgid: int) -> bool:
        return msgid in self._builders

    def build(self, msgid: int, snap: TelemetrySnapshot, now_s: float) -> mavlink.MAVLink_message | None:
        """The message ``msgid`` now, or None if there is nothing to say yet (no home)."""
        return self._builders[msgid](snap, now_s)

    @staticmethod
    def _boot_ms(now_s: float) -> int:
        return int(now_s * 1000.0) & 0xFFFFFFFF

    def heartbeat(self, snap: TelemetrySnapshot, now_s: float) -> mavlink.MAVLink_message:
        s = self.ap.state
        base = BASE_MODE_FLAGS | (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if s.armed else 0)
        if s.crashed or s.failed:  # a failure: sitl_bridge.autopilot.vehicle_failure
            status = mavlink.MAV_STATE_EMERGENCY
        elif not self.ap.is_ready(now_s):
            status = mavlink.MAV_STATE_BOOT
        else:
            status = mavlink.MAV_STATE_ACTIVE if s.armed else mavlink.MAV_STATE_STANDBY
        dialect = self.ap.config.dialect
        return mavlink.MAVLink_heartbeat_message(dialect.vehicle_type, dialect.autopilot, base,
                                                 custom_mode_of(s.mode, dialect), status, 3)

    def sys_status(self, snap: TelemetrySnapshot, now_s: float) -> mavlink.MAVLink_message:
        ready = self.ap.is_ready(now_s)
        health = SENSORS_PRESENT | mavlink.MAV_SYS_STATUS_PREARM_CHECK if ready else SENSORS_HEALTHY_BOOT
        volts = CELL_COUNT * (CELL_EMPTY_V + (CELL_FULL_V - CELL_EMPTY_V) * self.battery_pct / 100.0)
        return mavlink.MAVLink_sys_status_message(
            SENSORS_PRESENT, SENSORS_PRESENT, health, 200, round(volts * 1000), -1,
            round(self.battery_pct), 0, 0, 0, 0, 0, 0, 0, 0, 0)

    def system_time(self, snap: TelemetrySnapshot, now_s: float) -> mavlink.MAVLink_message:
        return mavlink.MAVLink_system_time_message(self.unix_time_us, self._boot_ms(now_s))

    def gps_raw_int(self, snap: TelemetrySnapshot, now_s: float) -> mavlink.MAVLink_message:
        i, ready = self.i, self.ap.is_ready(now_s)
        cog = round(math.degrees(math.atan2(snap.vy[i], snap.vx[i])) * 100) % 36000
        return mavlink.MAVLink_gps_raw_int_message(
            int(now_s * 1e6), mavlink.GPS_FIX_TYPE_3D_FIX if ready else mavlink.GPS_FIX_TYPE_NO_FIX,
            snap.lat_e7[i], snap.lon_e7[i], snap.alt_mm[i], 70, 100,
            min(round(snap.ground_speed_m_s[i] * 100), UINT16_MAX - 1), cog, 12 if ready else 0,
            snap.alt_mm[i], 500, 800, 200, 0, 0)

    def attitude(self, snap: TelemetrySnapshot, now_s: float) -> mavlink.MAVLink_message:
        i = self.i
        return mavlink.MAVLink_attitude_message(self._boot_ms(now_s), snap.roll[i], snap.pitch[i], snap.yaw[i],
                                                0.0, 0.0, snap.yawspeed[i])

    def attitude_quaternion(self, snap: TelemetrySnapshot, now_s: float) -> mavlink.MAVLink_message:
        i = self.i
        w, x, y, z = snap.q[i]
        return mavlink.MAVLink_attitude_quaternion_message(self._boot_ms(now_s), w, x, y, z, 0.0, 0.0,
                                                           snap.yawspeed[i], [0.0, 0.0, 0.0, 0.0])

    def local_position_ned(self, snap: TelemetrySnapshot, now_s: float) -> mavlink.MAVLink_message:
        i = self.i
        return mavlink.MAVLink_local_position_ned_message(self._boot_ms(now_s), snap.x[i], snap.y[i], snap.z[i],
                                                          snap.vx[i], snap.vy[i], snap.vz[i])

    def global_position_int(self, snap: TelemetrySnapshot, now_s: float) -> mavlink.MAVLink_message:
        i = self.i
        return mavlink.MAVLink_global_position_int_message(
            self._boot_ms(now_s), snap.lat_e7[i], snap.lon_e7[i], snap.alt_mm[i], snap.rel_alt_mm[i],
            snap.vx_cm[i], snap.vy_cm[i], snap.vz_cm[i], snap.hdg_cdeg[i])

    def vfr_hud(self, snap: TelemetrySnapshot, now_s: float) -> mavlink.MAVLink_message:
        i = self.i
        speed = snap.ground_speed_m_s[i]
        return mavlink.MAVLink_vfr_hud_message(speed, speed, snap.hdg_cdeg[i] // 100,
                                               50 if self.ap.state.armed else 0,
                                               snap.alt_mm[i] / 1000.0, -snap.vz[i])

    def battery_status(self, snap: TelemetrySnapshot, now_s: float) -> mavlink.MAVLink_message:
        cell_mv = round(1000 * (CELL_EMPTY_V + (CELL_FULL_V - CELL_EMPTY_V) * self.battery_pct / 100.0))
        voltages = [cell_mv] * CELL_COUNT + [UINT16_MAX] * (10 - CELL_COUNT)
        return mavlink.MAVLink_battery_status_message(
            0, mavlink.MAV_BATTERY_FUNCTION_ALL, mavlink.MAV_BATTERY_TYPE_LIPO, INT16_MAX, voltages, -1, -1, -1,
            round(self.battery_pct), 0, mavlink.MAV_BATTERY_CHARGE_STATE_OK, [0, 0, 0, 0], 0, 0)

    def home_position(self, snap: TelemetrySnapshot, now_s: float) -> mavlink.MAVLink_message | None:
        if not self.ap.is_ready(now_s):
            return None
        lat, lon, alt = self._home_geo
        n, e, d = self.ap.to_local(self.ap.config.home_ned_m)
        return mavlink.MAVLink_home_position_message(
            round(lat * 1e7), round(lon * 1e7), round(alt * 1000), n, e, d, [1.0, 0.0, 0.0, 0.0],
            0.0, 0.0, 0.0, int(now_s * 1e6))

    def gps_global_origin(self, snap: TelemetrySnapshot, now_s: float) -> mavlink.MAVLink_message | None:
        """Where the vehicle's local frame has its origin (none before the estimator is up)."""
        if not self.ap.is_ready(now_s):
            return None
        lat, lon, alt = self.origin.ned_to_geodetic_scalar(*self.ap.local_origin_ned_m)
        return mavlink.MAVLink_gps_global_origin_message(round(lat * 1e7), round(lon * 1e7), round(alt * 1000),
                                                         int(now_s * 1e6))

    def extended_sys_state(self, snap: TelemetrySnapshot, now_s: float) -> mavlink.MAVLink_message:
        return mavlink.MAVLink_extended_sys_state_message(mavlink.MAV_VTOL_STATE_UNDEFINED, self.ap.landed_state())

    def autopilot_version(self, snap: TelemetrySnapshot, now_s: float) -> mavlink.MAVLink_message:
        dialect = self.ap.config.dialect
        return mavlink.MAVLink_autopilot_version_message(
            dialect.capabilities or 0, dialect.flight_sw_version or 0, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0,
            self._uid, list(self._uid.to_bytes(8, "little")) + [0] * 10)
