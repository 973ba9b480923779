"""The MAVSDK backend: the native MAVSDK core (``mavsdk`` 4.x, in-process through ctypes).

Uses the blocking API of the ``Action``, ``Offboard`` and ``Telemetry`` plugins. Telemetry
streams (position/velocity NED, global position, heading, flight mode, armed, landed state,
health, home) are subscribed once; their callbacks, on MAVSDK's callback thread, only store
the latest values in a :class:`~sitl_bridge.links.state.TelemetryStore`. HEARTBEATs come
through the ``MavlinkDirect`` plugin so link loss uses the same 3 s rule as the pymavlink
backend, and their ``system_status`` (MAV_STATE) is kept as the pymavlink backend keeps it.
Offboard setpoints are re-sent by MAVSDK itself at 20 Hz.

MAVSDK has no MAVLink 2 signing (it sends unsigned and does not check signatures), so this
backend takes no key; :func:`sitl_bridge.links.factory.open_link` refuses the combination.
"""

from __future__ import annotations

import json
import logging
import math
import time
from collections.abc import Sequence
from typing import Any

from sitl_bridge.links.base import (
    AutopilotLink,
    Clock,
    CommandRejectedError,
    LinkCallback,
    LinkError,
    VehicleTelemetry,
    takeoff_done,
    validate_velocity,
)
from sitl_bridge.links.state import LinkMonitor, TelemetryStore
from sitl_bridge.mavlink.dialects import ARDUPILOT, PX4
from sitl_bridge.mavlink.urls import LinkUrl

log = logging.getLogger(__name__)
COMMAND_ATTEMPTS = 3  # calls of one action or offboard command that ends in TIMEOUT
core_log = logging.getLogger("mavsdk.core")

#: MAVSDK's ``Autopilot`` enum (System.autopilot_type) -> the dialect name the links report.
_AUTOPILOT_NAMES = {0: "unknown", 1: PX4.name, 2: ARDUPILOT.name, 3: "generic"}
#: MAVSDK reports every autopilot's mode by its own ``FlightMode`` names, the PX4 dialect's names.
OFFBOARD_MODE, HOLD_MODE = PX4.offboard_mode, PX4.hold_mode

#: The telemetry streams an agent asks for (MAVSDK ``Telemetry.set_rate_<name>``, which sends
#: MAV_CMD_SET_MESSAGE_INTERVAL) and the rate it needs, Hz of vehicle time: local position and
#: velocity (LOCAL_POSITION_NED) five times per 0.5 s decision step; global position
#: (GLOBAL_POSITION_INT: the home check and heading) at 5 Hz; the attitude streams (ATTITUDE,
#: ATTITUDE_QUATERNION), which the agent never reads, at 0.1 Hz (MAVSDK's rate 0 asks for the
#: vehicle's default rate, measured: the stream stayed at 50 Hz). The simulated PX4 streams
#: all four at 50 Hz on a new link: 200 messages a second per vehicle that every agent would
#: decode for nothing (issue 15).
STREAM_RATES_HZ: dict[str, float] = {
    "position_velocity_ned": 10.0,
    "position": 5.0,
    "attitude_euler": 0.1,
    "attitude_quaternion": 0.1,
}


def heartbeat_system_status(fields_json: str) -> int | None:
    """``system_status`` (MAV_STATE) of a HEARTBEAT as ``MavlinkDirect`` hands it over (its
    fields as JSON); None when the text has no such integer field."""
    try:
        value = json.loads(fields_json).get("system_status")
    except (ValueError, AttributeError):
        return None
    return value if isinstance(value, int) and not isinstance(value, bool) else None


class MavsdkLink(AutopilotLink):
    """An :class:`AutopilotLink` over MAVSDK. ``system_id`` None takes the first autopilot."""

    backend = "mavsdk"

    def __init__(self, url: LinkUrl, *, system_id: int | None = None, component_type: str = "ground_station",
                 clock: Clock = time.monotonic) -> None:
        self.url = url
        self._expected_sysid = system_id
        self._component_type = component_type
        self._store = TelemetryStore(clock)
        self._monitor = LinkMonitor(self._store, f"mavsdk-{self.url.port or self.url.device}")
        self._mavsdk: Any = None
        self._system: Any = None
        self._action: Any = None
        self._offboard: Any = None
        self._telemetry: Any = None
        self._direct: Any = None
        self._health: Any = None
        self._home_ok = False
        self._sysid = 0

    # --- connection -------------------------------------------------------------------
    def connect(self, timeout_s: float = 30.0) -> None:
        from mavsdk import ComponentType, Configuration, ConnectionResult, Mavsdk

        _route_core_logs()
        kinds = {"ground_station": ComponentType.GROUND_STATION,
                 "companion_computer": ComponentType.COMPANION_COMPUTER}
        if self._component_type not in kinds:
            raise LinkError(f"mavsdk link: component type {self._component_type!r} is not one of {sorted(kinds)}")
        deadline_s = self._store.clock() + timeout_s
        self._mavsdk = Mavsdk(Configuration.create_with_component_type(kinds[self._component_type]))
        result = self._mavsdk.add_any_connection(self.url.mavsdk_url())
        if result != ConnectionResult.SUCCESS:
            self.close()
            raise LinkError(f"mavsdk link: cannot open {self.url}: {ConnectionResult(result).name}"
                            + (" (is the port already in use?)" if result == ConnectionResult.BIND_ERROR else ""))
        self._system = self._find_system(timeout_s)
        self._sysid = self._system.get_system_id()
        self._make_plugins()
        self._subscribe()
        self._request_streams()
        self._monitor.start()
        # The autopilot was heard already, so its HEARTBEATs flow; on a loaded machine starting
        # 32 agents the first one can still take seconds to reach the store, so the wait shares
        # the connect deadline rather than a fixed 5 s of its own (at least 1 s remains).
        remaining_s = max(deadline_s - self._store.clock(), 1.0)
        self._store.wait_for(lambda t: t.link_alive, remaining_s, "the first HEARTBEAT")
        log.info("mavsdk link: connected to system %d on %s", self._sysid, self.url)

    def _find_system(self, timeout_s: float) -> Any:
        deadline = self._store.clock() + timeout_s
        if self._expected_sysid is None:
            system = self._mavsdk.first_autopilot(timeout_s)
            if system is None:
                self.close()
                raise LinkError(f"mavsdk link: no autopilot heard on {self.url} within {timeout_s:g} s")
            return system
        while self._store.clock() < deadline:
            for system in self._mavsdk.get_systems():
                if system.get_system_id() == self._expected_sysid and system.has_autopilot():
                    return system
            self._mavsdk.first_autopilot(0.2)
        self.close()
        raise LinkError(f"mavsdk link: no autopilot with system id {self._expected_sysid} "
                        f"on {self.url} within {timeout_s:g} s")

    def _make_plugins(self) -> None:
        from mavsdk.plugins.action import Action
        from mavsdk.plugins.mavlink_direct import MavlinkDirect
        from mavsdk.plugins.offboard import Offboard
        from mavsdk.plugins.telemetry import Telemetry

        self._action = Action(self._system)
        self._offboard = Offboard(self._system)
        self._telemetry = Telemetry(self._system)
        self._direct = MavlinkDirect(self._system)
        autopilot = _AUTOPILOT_NAMES.get(int(self._system.autopilot_type()), "unknown")
        self._store.update(system_id=self._sysid, autopilot=autopilot)

    def _subscribe(self) -> None:
        store, tel = self._store, self._telemetry

        def on_pos_vel(pv: Any, _ud: Any) -> None:
            p, v = pv.position, pv.velocity
            store.update(position_ned_m=(p.north_m, p.east_m, p.down_m),
                         velocity_ned_m_s=(v.north_m_s, v.east_m_s, v.down_m_s))

        def on_position(p: Any, _ud: Any) -> None:
            store.update(lat_deg=p.latitude_deg, lon_deg=p.longitude_deg,
                         alt_amsl_m=p.absolute_altitude_m, relative_alt_m=p.relative_altitude_m)

        def on_health(h: Any, _ud: Any) -> None:
            self._health = h
            store.update()

        def on_home(_home: Any, _ud: Any) -> None:
            self._home_ok = True
            store.update()

        def on_heartbeat(msg: Any, _ud: Any) -> None:
            if msg.system_id == self._sysid and msg.component_id == 1:
                status = heartbeat_system_status(msg.fields_json)
                store.update(heartbeat=True, **({} if status is None else {"system_status": status}))

        tel.subscribe_position_velocity_ned(on_pos_vel)
        tel.subscribe_position(on_position)
        tel.subscribe_heading(lambda h, _ud: store.update(yaw_deg=h.heading_deg))
        tel.subscribe_flight_mode(lambda m, _ud: store.update(flight_mode=m.name))
        tel.subscribe_armed(lambda a, _ud: store.update(armed=bool(a)))
        tel.subscribe_landed_state(lambda s, _ud: store.update(landed_state=s.name))
        tel.subscribe_health(on_health)
        tel.subscribe_home(on_home)
        self._direct.subscribe_message("HEARTBEAT", on_heartbeat)

    def _request_streams(self) -> None:
        """Ask for :data:`STREAM_RATES_HZ`; a vehicle that refuses keeps its defaults (logged):
        more traffic, never less telemetry."""
        for name, rate_hz in STREAM_RATES_HZ.items():
            try:
                getattr(self._telemetry, f"set_rate_{name}")(rate_hz)
            except Exception as exc:  # TelemetryError: the stream stays at the vehicle's rate
                log.warning("mavsdk link: could not set the %s rate to %g Hz: %s", name, rate_hz, exc)

    def wait_healthy(self, timeout_s: float = 30.0) -> None:
        def healthy(t: VehicleTelemetry) -> bool:
            h = self._health
            return (h is not None and h.is_local_position_ok and h.is_global_position_ok
                    and (h.is_home_position_ok or self._home_ok) and (h.is_armable or t.armed)
                    and t.landed_state != "UNKNOWN" and t.has_position)

        self._store.wait_for(healthy, timeout_s, f"a healthy vehicle ({self._health_text()})")

    def _health_text(self) -> str:
        h = self._health
        if h is None:
            return "no health report yet"
        names = ("is_local_position_ok", "is_global_position_ok", "is_home_position_ok", "is_armable")
        return ", ".join(f"{n[3:]}={getattr(h, n)}" for n in names)

    def telemetry(self) -> VehicleTelemetry:
        return self._store.snapshot()

    def link_alive(self) -> bool:
        return self._store.snapshot().link_alive

    def on_link_change(self, callback: LinkCallback) -> None:
        self._monitor.add_callback(callback)

    def close(self) -> None:
        self._monitor.stop()
        self._store.close()
        if self._mavsdk is not None:
            mavsdk, self._mavsdk = self._mavsdk, None
            self._action = self._offboard = self._telemetry = self._direct = self._system = None
            mavsdk.destroy()

    # --- actions ----------------------------------------------------------------------
    def _call(self, what: str, func: Any, *args: Any) -> Any:
        from mavsdk.plugins.action import ActionError
        from mavsdk.plugins.offboard import OffboardError

        if func is None or self._mavsdk is None:
            raise LinkError(f"mavsdk link: {what} needs a connected link (call connect first)")
        # MAVSDK resends a command a few times before it reports TIMEOUT; on a lossy link that
        # can still fail, so a timed-out call (every one used here is idempotent) is repeated.
        for attempt in range(1, COMMAND_ATTEMPTS + 1):
            try:
                return func(*args)
            except (ActionError, OffboardError) as exc:
                result = exc.result.name
                if result != "TIMEOUT" or attempt == COMMAND_ATTEMPTS:
                    raise CommandRejectedError(f"mavsdk link: {what} failed: {result}"
                                               + (f" ({attempt} attempts)" if attempt > 1 else "")) from None
                log.warning("mavsdk link: %s timed out (attempt %d of %d); sending it again",
                            what, attempt, COMMAND_ATTEMPTS)

    def arm(self, timeout_s: float = 10.0) -> None:
        if self.telemetry().armed:
            return
        self._call("arm", self._action and self._action.arm)
        self._store.wait_for(lambda t: t.armed, timeout_s, "armed")

    def takeoff(self, altitude_m: float, timeout_s: float = 60.0, *, wait: bool = True) -> None:
        if not math.isfinite(altitude_m) or altitude_m <= 0:
            raise LinkError(f"mavsdk link: takeoff altitude must be a positive number of metres, got {altitude_m}")
        self._call("set takeoff altitude", self._action and self._action.set_takeoff_altitude, float(altitude_m))
        self._call("takeoff", self._action and self._action.takeoff)
        if wait:
            self._store.wait_for(lambda t: takeoff_done(t, altitude_m), timeout_s, f"takeoff to {altitude_m:g} m")

    def start_offboard(self, initial_velocity_ned_m_s: Sequence[float] = (0.0, 0.0, 0.0),
                       yaw_deg: float | None = None, timeout_s: float = 10.0) -> None:
        v_north_m_s, v_east_m_s, v_down_m_s = initial_velocity_ned_m_s
        self.set_velocity_ned(v_north_m_s, v_east_m_s, v_down_m_s, yaw_deg=yaw_deg)
        self._call("offboard start", self._offboard and self._offboard.start)
        self._store.wait_for(lambda t: t.flight_mode == OFFBOARD_MODE, timeout_s, f"{OFFBOARD_MODE} mode")

    def set_velocity_ned(self, v_north_m_s: float, v_east_m_s: float, v_down_m_s: float,
                         yaw_deg: float | None = None) -> None:
        from mavsdk.plugins.offboard import VelocityNedYaw

        north, east, down = validate_velocity((v_north_m_s, v_east_m_s, v_down_m_s))
        if yaw_deg is None:
            yaw_deg = self.telemetry().yaw_deg
            yaw_deg = yaw_deg if math.isfinite(yaw_deg) else 0.0
        self._call("set velocity", self._offboard and self._offboard.set_velocity_ned,
                   VelocityNedYaw(north, east, down, float(yaw_deg)))

    def offboard_active(self) -> bool:
        if self._offboard is None:
            return False
        return bool(self._offboard.is_active()) and self.telemetry().flight_mode == OFFBOARD_MODE

    def _stop_offboard(self) -> bool:
        """Stop MAVSDK's setpoint stream; True if it was streaming (stop also selects Hold)."""
        if self._offboard is not None and self._offboard.is_active():
            self._call("offboard stop", self._offboard.stop)
            return True
        return False

    def hold(self, timeout_s: float = 10.0) -> None:
        if not self._stop_offboard():
            self._call("hold", self._action and self._action.hold)
        self._store.wait_for(lambda t: t.flight_mode == HOLD_MODE, timeout_s, f"{HOLD_MODE} mode")

    def land(self, timeout_s: float | None = None) -> None:
        self._stop_offboard()
        self._call("land", self._action and self._action.land)
        if timeout_s is not None:
            self._store.wait_for(lambda t: t.landed_state == "ON_GROUND", timeout_s, "landed")

    def return_to_launch(self) -> None:
        self._stop_offboard()
        self._call("return to launch", self._action and self._action.return_to_launch)



def _route_core_logs() -> None:
    """Send the MAVSDK core's log lines (printed to stdout by default) to :mod:`logging`.

    MAVSDK keeps one log callback per process; subscribing again replaces it with an equal one.
    """
    from mavsdk import LogLevel, log_subscribe

    levels = {LogLevel.DEBUG: logging.DEBUG, LogLevel.INFO: logging.INFO, LogLevel.WARN: logging.WARNING,
              LogLevel.ERROR: logging.ERROR}

    def on_log(level: Any, message: str, _file: str | None, _line: int) -> bool:
        core_log.log(levels.get(level, logging.INFO), "%s", message)
        return True  # suppress MAVSDK's own printing

    log_subscribe(on_log)
