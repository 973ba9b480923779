"""The pymavlink backend: PX4 and ArduCopter over ``mavutil``, with MAVLink 2 signing.

A reader thread (:class:`~sitl_bridge.links.pymavlink_io.MavlinkIO`) parses HEARTBEAT,
LOCAL_POSITION_NED, GLOBAL_POSITION_INT, ATTITUDE, EXTENDED_SYS_STATE, SYS_STATUS,
HOME_POSITION, COMMAND_ACK, PARAM_VALUE and STATUSTEXT from the vehicle (the first system
whose HEARTBEAT names an autopilot, or ``system_id``). Commands are COMMAND_LONG, re-sent up
to 3 times until a COMMAND_ACK (IN_PROGRESS extends the wait). Modes change with DO_SET_MODE
using the dialect chosen by the HEARTBEAT's autopilot field (:mod:`sitl_bridge.mavlink.dialects`:
PX4 or ArduCopter), which also says how to take off, land and which streams to ask for.
Offboard velocity is SET_POSITION_TARGET_LOCAL_NED (frame LOCAL_NED, type_mask 2503 with yaw,
3527 holding heading), re-sent by a streaming thread at 20 Hz.

Signing: with ``signing_key`` every outgoing frame is signed; incoming unsigned frames are
refused (and counted) except radio status, unless ``accept_unsigned`` is set; so are wrongly
signed and replayed ones. ``signing_state_path`` persists the signing timestamp (see
:mod:`~sitl_bridge.mavlink.signing_session`); without it a restart relies on the clock alone.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Sequence
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from sitl_bridge.links.base import (
    LANDED_STATES,
    SETPOINT_RATE_HZ,
    AutopilotLink,
    Clock,
    LinkCallback,
    LinkError,
    VehicleTelemetry,
    takeoff_done,
    validate_velocity,
)
from sitl_bridge.links.pymavlink_commands import CommandChannel
from sitl_bridge.links.pymavlink_io import MavlinkIO
from sitl_bridge.links.state import LinkMonitor, TelemetryStore
from sitl_bridge.links.stream_budget import interval_us, stream_rates_hz
from sitl_bridge.mavlink.dialects import PX4, AltitudeReference, Dialect, ParamRole, dialect_for
from sitl_bridge.mavlink.urls import LinkUrl

log = logging.getLogger(__name__)

#: SET_POSITION_TARGET_LOCAL_NED type_mask: velocity and yaw used (2503), or velocity only.
TYPE_MASK_VELOCITY_YAW = (mavlink.POSITION_TARGET_TYPEMASK_X_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_Y_IGNORE
                          | mavlink.POSITION_TARGET_TYPEMASK_Z_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE
                          | mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE
                          | mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)
TYPE_MASK_VELOCITY = TYPE_MASK_VELOCITY_YAW | mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE
#: EXTENDED_SYS_STATE is asked for at this rate if a dialect does not list it and it has not come.
EXTENDED_SYS_STATE_HZ = 5.0
PREARM_SETPOINT_S = 0.5


class PymavlinkLink(AutopilotLink):
    """An :class:`AutopilotLink` over pymavlink; PX4 or ArduCopter, signed or not."""

    backend = "pymavlink"

    def __init__(self, url: LinkUrl, *, system_id: int | None = None, signing_key: bytes | None = None,
                 accept_unsigned: bool = False, clock: Clock = time.monotonic,
                 signing_state_path: str | None = None) -> None:
        self.url = url
        self._expected_sysid = system_id
        self._signing_key = signing_key
        self._accept_unsigned = accept_unsigned
        self._signing_state_path = signing_state_path
        self._store = TelemetryStore(clock)
        self._monitor = LinkMonitor(self._store, f"pymavlink-{self.url.port or self.url.device}")
        self._io: MavlinkIO | None = None
        self._commands: CommandChannel | None = None
        self._dialect: Dialect = PX4
        self._sysid = 0
        self._seen: set[str] = set()
        self._prearm_ok = True
        self._custom_mode = 0
        self._statustexts: list[str] = []
        self._setpoint: tuple[tuple[float, float, float], float | None] | None = None
        self._streaming = threading.Event()
        self._stop = threading.Event()
        self._streamer = threading.Thread(target=self._stream_loop, name=f"pymavlink-setpoints-{self.url}",
                                          daemon=True)
        self._t0 = clock()

    # --- connection -------------------------------------------------------------------
    def connect(self, timeout_s: float = 30.0) -> None:
        self._io = MavlinkIO(self.url, self._on_message, signing_key=self._signing_key,
                             accept_unsigned=self._accept_unsigned, signing_state_path=self._signing_state_path)
        self._io.start()
        try:
            source = "" if self._expected_sysid is None else f" from system id {self._expected_sysid}"
            self._store.wait_for(lambda t: t.system_id != 0, timeout_s, f"an autopilot HEARTBEAT{source} on {self.url}")
        except LinkError as exc:
            self.close()
            raise LinkError(f"pymavlink link: {exc}{self._heard_text()}") from None
        self._commands = CommandChannel(self._io, self._sysid, self._store.clock)
        self._monitor.start()
        self._streamer.start()
        self._request_streams()
        log.info("pymavlink link: connected to %s system %d on %s%s", self._dialect.name, self._sysid,
                 self.url, " (signed)" if self._signing_key else "")

    def _heard_text(self) -> str:
        if self._io is None or not self._io.rejects:
            return ""
        rejects = self._io.rejects
        refused = sum(rejects[k] for k in ("unsigned", "bad_signature", "replay", "stale_timestamp"))
        hint = (f"; {refused} failed the signature check (unsigned, bad_signature, replay or stale_timestamp): "
                "is the vehicle signing with the same key?") if refused else ""
        return f" (frames dropped: {dict(rejects)}{hint})"

    def _request_streams(self) -> None:
        commands = self._require_commands()
        commands.send_long(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_HOME_POSITION)
        rates_hz = stream_rates_hz(self.url, self._dialect)  # fewer, slower streams on a slow serial line
        for msgid, rate_hz in rates_hz.items():
            commands.send_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msgid, interval_us(rate_hz))
        if mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE not in rates_hz and "EXTENDED_SYS_STATE" not in self._seen:
            commands.send_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
                               1e6 / EXTENDED_SYS_STATE_HZ)

    def wait_healthy(self, timeout_s: float = 30.0) -> None:
        needed = ("LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "HOME_POSITION", "EXTENDED_SYS_STATE")

        def healthy(t: VehicleTelemetry) -> bool:
            return all(n in self._seen for n in needed) and (self._prearm_ok or t.armed) and t.link_alive

        deadline = self._store.clock() + timeout_s
        while True:
            remaining = deadline - self._store.clock()
            try:
                self._store.wait_for(healthy, max(0.0, min(2.0, remaining)), "a healthy vehicle")
                return
            except LinkError:
                if remaining <= 2.0:
                    missing = [n for n in needed if n not in self._seen]
                    missing += [] if self._prearm_ok else ["pre-arm checks (SYS_STATUS)"]
                    raise LinkError(f"pymavlink link: vehicle not healthy after {timeout_s:g} s; missing: "
                                    f"{', '.join(missing) or 'a live link'}") from None
                self._request_streams()  # HOME_POSITION is re-requested every 2 s, as MAVSDK does

    def telemetry(self) -> VehicleTelemetry:
        return self._store.snapshot()

    def link_alive(self) -> bool:
        return self._store.snapshot().link_alive

    def on_link_change(self, callback: LinkCallback) -> None:
        self._monitor.add_callback(callback)

    @property
    def rejects(self) -> dict[str, int]:
        """Dropped incoming frames by reason (bad_data, bad_signature, truncated, ...)."""
        return dict(self._io.rejects) if self._io else {}

    @property
    def status_texts(self) -> list[str]:
        """STATUSTEXT lines received from the vehicle, oldest first (last 50)."""
        return list(self._statustexts)

    def close(self) -> None:
        self._stop.set()
        self._streaming.clear()
        if self._streamer.is_alive():
            self._streamer.join(timeout=2.0)
        self._monitor.stop()
        self._store.close()
        if self._io is not None:
            self._io.close()

    # --- receiving --------------------------------------------------------------------
    def _on_message(self, msg: Any) -> None:
        kind = msg.get_type()
        src = msg.get_srcSystem()
        if kind == "HEARTBEAT":
            self._on_heartbeat(msg, src)
            return
        if src != self._sysid or self._sysid == 0:
            return
        handler = _HANDLERS.get(kind)
        if handler is not None:
            self._seen.add(kind)
            handler(self, msg)
        if kind == "COMMAND_ACK" and self._commands is not None:
            self._commands.on_ack(msg)
        elif kind == "PARAM_VALUE" and self._commands is not None:
            self._commands.on_param_value(msg)

    def _on_heartbeat(self, msg: Any, src: int) -> None:
        if msg.get_srcComponent() != 1:
            return
        if self._sysid == 0:
            dialect = dialect_for(msg.autopilot)
            if dialect is None or (self._expected_sysid is not None and src != self._expected_sysid):
                return
            self._dialect, self._sysid = dialect, src
            self._store.update(system_id=src, autopilot=dialect.name)
        if src != self._sysid:
            return
        self._custom_mode = msg.custom_mode
        self._store.update(heartbeat=True, armed=bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED),
                           flight_mode=self._dialect.mode_name(msg.custom_mode), system_status=int(msg.system_status))

    def _on_local_position(self, msg: Any) -> None:
        self._store.update(position_ned_m=(msg.x, msg.y, msg.z), velocity_ned_m_s=(msg.vx, msg.vy, msg.vz))

    def _on_global_position(self, msg: Any) -> None:
        values: dict[str, Any] = {"lat_deg": msg.lat * 1e-7, "lon_deg": msg.lon * 1e-7,
                                  "alt_amsl_m": msg.alt * 1e-3, "relative_alt_m": msg.relative_alt * 1e-3}
        if msg.hdg != 65535:
            values["yaw_deg"] = msg.hdg * 0.01
        self._store.update(**values)

    def _on_attitude(self, msg: Any) -> None:
        self._store.update(yaw_deg=math.degrees(msg.yaw) % 360.0)

    def _on_extended_sys_state(self, msg: Any) -> None:
        state = msg.landed_state
        self._store.update(landed_state=LANDED_STATES[state] if 0 <= state < len(LANDED_STATES) else "UNKNOWN")

    def _on_sys_status(self, msg: Any) -> None:
        # The latest SYS_STATUS decides: one that does not report pre-arm checks clears an
        # earlier failure (else a single forged SYS_STATUS would block arming for good).
        present = msg.onboard_control_sensors_present & mavlink.MAV_SYS_STATUS_PREARM_CHECK
        self._prearm_ok = not present or bool(msg.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_PREARM_CHECK)

    def _on_statustext(self, msg: Any) -> None:
        text = msg.text if isinstance(msg.text, str) else bytes(msg.text).decode("utf-8", "replace")
        log.info("vehicle %d: %s", self._sysid, text)
        self._statustexts = [*self._statustexts[-49:], text]

    # --- commands ---------------------------------------------------------------------
    def _require_commands(self) -> CommandChannel:
        if self._commands is None:
            raise LinkError("pymavlink link: not connected (call connect first)")
        return self._commands

    def _set_mode(self, mode: str, timeout_s: float) -> None:
        params = self._dialect.set_mode_params(mode, self.telemetry().armed)
        self._require_commands().command(f"set mode {mode}", mavlink.MAV_CMD_DO_SET_MODE, *params)
        self._store.wait_for(lambda t: t.flight_mode == mode, timeout_s, f"{mode} mode")

    def arm(self, timeout_s: float = 10.0) -> None:
        if self.telemetry().armed:
            return
        arm_mode = self._dialect.arm_in_mode
        if arm_mode is not None and self.telemetry().flight_mode != arm_mode:
            self._set_mode(arm_mode, timeout_s)
        self._require_commands().command("arm", mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
        self._store.wait_for(lambda t: t.armed, timeout_s, "armed")

    def takeoff(self, altitude_m: float, timeout_s: float = 60.0, *, wait: bool = True) -> None:
        if not math.isfinite(altitude_m) or altitude_m <= 0:
            raise LinkError(f"pymavlink link: takeoff altitude must be a positive number of metres, got {altitude_m}")
        commands = self._require_commands()
        nan = math.nan
        if self._dialect.takeoff_altitude is AltitudeReference.HOME:
            commands.command("takeoff", mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, nan, 0, 0, float(altitude_m))
        else:  # param7 is AMSL: set the default takeoff height above home and send NaN for it
            takeoff_alt = self._dialect.param(ParamRole.TAKEOFF_ALTITUDE)
            commands.set_param_float(takeoff_alt.name, takeoff_alt.from_si(float(altitude_m)))
            commands.command("takeoff", mavlink.MAV_CMD_NAV_TAKEOFF, nan, nan, nan, nan, nan, nan, nan)
        if wait:
            self._store.wait_for(lambda t: takeoff_done(t, altitude_m), timeout_s, f"takeoff to {altitude_m:g} m")

    def start_offboard(self, initial_velocity_ned_m_s: Sequence[float] = (0.0, 0.0, 0.0),
                       yaw_deg: float | None = None, timeout_s: float = 10.0) -> None:
        v_north_m_s, v_east_m_s, v_down_m_s = initial_velocity_ned_m_s
        self.set_velocity_ned(v_north_m_s, v_east_m_s, v_down_m_s, yaw_deg=yaw_deg)
        self._streaming.set()
        self._stop.wait(PREARM_SETPOINT_S)  # PX4 needs a live setpoint stream before OFFBOARD
        self._set_mode(self._dialect.offboard_mode, timeout_s)

    def set_velocity_ned(self, v_north_m_s: float, v_east_m_s: float, v_down_m_s: float,
                         yaw_deg: float | None = None) -> None:
        velocity = validate_velocity((v_north_m_s, v_east_m_s, v_down_m_s))
        if yaw_deg is not None and not math.isfinite(yaw_deg):
            raise LinkError(f"pymavlink link: yaw {yaw_deg} is not finite")
        self._setpoint = (velocity, yaw_deg)
        if self._streaming.is_set():
            self._send_setpoint()

    def offboard_active(self) -> bool:
        return self._streaming.is_set() and self.telemetry().flight_mode == self._dialect.offboard_mode

    def _send_setpoint(self) -> None:
        setpoint, io = self._setpoint, self._io
        if setpoint is None or io is None or self._sysid == 0:
            return
        (vn, ve, vd), yaw_deg = setpoint
        mask = TYPE_MASK_VELOCITY if yaw_deg is None else TYPE_MASK_VELOCITY_YAW
        yaw_rad = 0.0 if yaw_deg is None else math.radians(yaw_deg)
        boot_ms = int((self._store.clock() - self._t0) * 1000) & 0xFFFFFFFF
        io.send(lambda m: m.set_position_target_local_ned_encode(
            boot_ms, self._sysid, 1, mavlink.MAV_FRAME_LOCAL_NED, mask, 0, 0, 0, vn, ve, vd, 0, 0, 0, yaw_rad, 0))

    def _stream_loop(self) -> None:
        period = 1.0 / SETPOINT_RATE_HZ
        while not self._stop.wait(period):
            if self._streaming.is_set():
                try:
                    self._send_setpoint()
                except OSError as exc:
                    log.debug("setpoint send failed: %s", exc)

    def hold(self, timeout_s: float = 10.0) -> None:
        self._streaming.clear()
        self._set_mode(self._dialect.hold_mode, timeout_s)

    def land(self, timeout_s: float | None = None) -> None:
        self._streaming.clear()
        if self._dialect.land_by_command:
            nan = math.nan
            self._require_commands().command("land", mavlink.MAV_CMD_NAV_LAND, nan, nan, nan, nan, nan, nan, nan)
        else:
            self._set_mode(self._dialect.land_mode, 10.0)
        if timeout_s is not None:
            self._store.wait_for(lambda t: t.landed_state == "ON_GROUND", timeout_s, "landed")

    def return_to_launch(self) -> None:
        self._streaming.clear()
        self._set_mode(self._dialect.rtl_mode, 10.0)


_HANDLERS = {
    "LOCAL_POSITION_NED": PymavlinkLink._on_local_position,
    "GLOBAL_POSITION_INT": PymavlinkLink._on_global_position,
    "ATTITUDE": PymavlinkLink._on_attitude,
    "EXTENDED_SYS_STATE": PymavlinkLink._on_extended_sys_state,
    "SYS_STATUS": PymavlinkLink._on_sys_status,
    "HOME_POSITION": lambda _link, _msg: None,
    "STATUSTEXT": PymavlinkLink._on_statustext,
}
