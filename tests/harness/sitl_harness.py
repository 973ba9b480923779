"""Helpers for the simulated-autopilot tests: an in-process fleet without sockets, a real
server on loopback UDP in a thread, and a small pymavlink client."""

from __future__ import annotations

import contextlib
import math
import os
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from sim.scenario import Scenario, load_scenario
from sitl_bridge.autopilot.autopilot import Autopilot
from sitl_bridge.autopilot.encoders import MessageBuilder
from sitl_bridge.autopilot.handler import VehicleHandler
from sitl_bridge.autopilot.mode_wire import custom_mode_of
from sitl_bridge.autopilot.telemetry import StreamSchedule
from sitl_bridge.mavlink.framing import FrameDecoder
from sitl_bridge.sitl.fleet import Fleet, FleetConfig, WorldTruth
from sitl_bridge.sitl.server import ServerConfig, SitlServer

#: PX4 HEARTBEAT custom_mode values (main mode << 16 | sub mode << 24), as a client sees them.
PX4_HOLD = (4 << 16) | (3 << 24)
PX4_OFFBOARD = 6 << 16
PX4_TAKEOFF = (4 << 16) | (2 << 24)
PX4_LAND = (4 << 16) | (6 << 24)
PX4_RTL = (4 << 16) | (5 << 24)
VELOCITY_MASK = 2503  # MAVSDK set_velocity_ned: velocity and yaw used


def wire_mode(ap: Autopilot) -> int:
    """The HEARTBEAT ``custom_mode`` vehicle ``ap`` announces for its mode now (its dialect's)."""
    return custom_mode_of(ap.state.mode, ap.config.dialect)


class FleetHarness:
    """A fleet driven tick by tick, with messages packed by a client encoder and decoded
    by the vehicle's real frame decoder: the autopilot logic without sockets or clock."""

    def __init__(self, n: int = 1, scenario: Scenario | None = None, world: WorldTruth | None = None,
                 ready_after_s: float = 1.0, dt_s: float = 0.01, origin: str = "scenario") -> None:
        self.fleet = Fleet(FleetConfig(scenario or load_scenario("paper"), n, ready_after_s=ready_after_s,
                                       origin=origin), world)
        self.now_s, self.dt_s = 0.0, dt_s
        self.handlers = []
        for i, ap in enumerate(self.fleet.autopilots):
            builder = MessageBuilder(ap, i, self.fleet.origin)
            self.handlers.append(VehicleHandler(ap, StreamSchedule(), builder, self.fleet.origin))
        self.client = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        self.decoder = FrameDecoder()

    def ap(self, i: int = 0) -> Autopilot:
        return self.fleet.autopilots[i]

    def custom_mode(self, i: int = 0) -> int:
        """Vehicle i's mode as its HEARTBEAT ``custom_mode`` (compare with ``PX4_HOLD`` etc.)."""
        return wire_mode(self.ap(i))

    def send(self, msg: mavlink.MAVLink_message, i: int = 0) -> list[mavlink.MAVLink_message]:
        """Deliver ``msg`` to vehicle i; returns (and clears) what it queued in reply."""
        frame = msg.pack(self.client)
        self.client.seq = (self.client.seq + 1) & 0xFF
        for decoded in self.decoder.decode(frame):
            self.handlers[i].handle(decoded, self.now_s)
        out = list(self.handlers[i].outbox)
        self.handlers[i].outbox.clear()
        return out

    def command(self, command: int, *params: float, i: int = 0, target: int | None = None) -> int | None:
        """COMMAND_LONG to vehicle i; the COMMAND_ACK result, or None if none came."""
        p = [*params, *([0.0] * (7 - len(params)))]
        sysid = i + 1 if target is None else target
        replies = self.send(mavlink.MAVLink_command_long_message(sysid, 1, command, 0, *p), i)
        acks = [m for m in replies if m.get_type() == "COMMAND_ACK"]
        return acks[0].result if acks else None

    def set_mode(self, main: int, sub: int = 0, i: int = 0) -> int | None:
        return self.command(mavlink.MAV_CMD_DO_SET_MODE, 1, main, sub, i=i)

    def velocity(self, vn: float, ve: float, vd: float, i: int = 0, yaw: float = 0.0) -> None:
        self.send(mavlink.MAVLink_set_position_target_local_ned_message(
            0, i + 1, 1, mavlink.MAV_FRAME_LOCAL_NED, VELOCITY_MASK, 0, 0, 0, vn, ve, vd, 0, 0, 0, yaw, 0), i)

    def run(self, seconds: float, every: Callable[[], None] | None = None, every_s: float = 0.05) -> None:
        """Step the fleet ``seconds``; call ``every`` each ``every_s`` (a setpoint stream)."""
        next_call = self.now_s
        for _ in range(round(seconds / self.dt_s)):
            if every is not None and self.now_s >= next_call - 1e-9:
                every()
                next_call += every_s
            self.fleet.step(self.now_s, self.dt_s)
            self.now_s += self.dt_s
            for handler in self.handlers:
                handler.tick(self.now_s)

    def run_until(self, predicate: Callable[[], bool], timeout_s: float,
                  every: Callable[[], None] | None = None) -> float:
        """Step until ``predicate()``; returns the simulated seconds it took."""
        start = self.now_s
        while not predicate():
            if self.now_s - start > timeout_s:
                raise AssertionError(f"condition not met within {timeout_s} simulated seconds")
            self.run(self.dt_s, every)
        return self.now_s - start

    def pos(self, i: int = 0) -> tuple[float, float, float]:
        return tuple(self.fleet.batch.pos_ned_m[i].tolist())  # type: ignore[return-value]

    def speed(self, i: int = 0) -> float:
        return float(math.sqrt(sum(v * v for v in self.fleet.batch.vel_ned_m_s[i].tolist())))

    def airborne_at(self, height_m: float = 2.5, i: int = 0) -> None:
        """Wait until ready, arm and take off to ``height_m`` (then Hold)."""
        self.ap(i).params.set("MIS_TAKEOFF_ALT", height_m)
        self.run_until(lambda: self.ap(i).is_ready(self.now_s), 10.0)
        assert self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, i=i) == mavlink.MAV_RESULT_ACCEPTED
        assert self.command(mavlink.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 7), i=i) == mavlink.MAV_RESULT_ACCEPTED
        self.run_until(lambda: self.custom_mode(i) == PX4_HOLD and self.ap(i).in_air, 30.0)


@contextlib.contextmanager
def running_sitl(target_ports: list[int], speed: float = 1.0, scenario: Scenario | None = None,
                 **config: Any) -> Iterator[SitlServer]:
    """A real server on loopback in a thread, vehicle i sending to ``target_ports[i]``;
    always stopped and closed. Vehicles share the scenario's local origin unless ``origin``
    says ``"per-vehicle"`` (the CLI's default)."""
    fleet_keys = {"ready_after_s", "battery_drain_pct_per_min", "autopilot", "origin", "failures"}
    fleet_kw = {"origin": "scenario"} | {k: config.pop(k) for k in list(config) if k in fleet_keys}
    fleet = FleetConfig(scenario or load_scenario("paper"), len(target_ports), **fleet_kw)
    server = SitlServer(ServerConfig(fleet, speed=speed, bind_host="127.0.0.1", bind_base_port=0,
                                     target_ports=tuple(target_ports), **config))
    thread = threading.Thread(target=server.serve, name="sitl-server", daemon=True)
    thread.start()
    try:
        yield server
    finally:
        server.stop()
        thread.join(timeout=10.0)
        server.close()
        assert not thread.is_alive(), "the server thread did not stop"


class MavClient:
    """A pymavlink ``udpin`` client on a free port (the vehicle sends to it first)."""

    def __init__(self) -> None:
        self.conn = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=255, source_component=190)
        self.port = self.conn.port.getsockname()[1]
        self.last: dict[str, Any] = {}
        self.texts: list[str] = []
        self.statustexts: list[Any] = []  # the STATUSTEXT messages themselves (severity and text)

    def close(self) -> None:
        self.conn.close()

    def _take(self, msg: Any) -> None:
        self.last[msg.get_type()] = msg
        if msg.get_type() == "STATUSTEXT":
            self.texts.append(msg.text)
            self.statustexts.append(msg)

    def wait(self, predicate: Callable[[Any], bool], timeout_s: float = 10.0,
             every: Callable[[], None] | None = None, every_s: float = 0.05) -> Any:
        """Read until a message satisfies ``predicate``; ``every`` runs each ``every_s``."""
        deadline, next_call = time.monotonic() + timeout_s, 0.0
        while time.monotonic() < deadline:
            if every is not None and time.monotonic() >= next_call:
                every()
                next_call = time.monotonic() + every_s
            msg = self.conn.recv_match(blocking=True, timeout=0.01)
            if msg is None or msg.get_type() == "BAD_DATA":
                continue
            self._take(msg)
            if predicate(msg):
                return msg
        raise AssertionError(f"no matching message within {timeout_s} s (last: {sorted(self.last)})")

    def wait_type(self, msg_type: str, cond: Callable[[Any], bool] = lambda m: True, timeout_s: float = 10.0,
                  every: Callable[[], None] | None = None) -> Any:
        return self.wait(lambda m: m.get_type() == msg_type and cond(m), timeout_s, every)

    def command(self, command: int, *params: float, target: int = 1, timeout_s: float = 3.0) -> int:
        p = [*params, *([0.0] * (7 - len(params)))]
        self.conn.mav.command_long_send(target, 1, command, 0, *p)
        ack = self.wait_type("COMMAND_ACK", lambda m: m.command == command, timeout_s)
        return ack.result

    def velocity(self, vn: float, ve: float, vd: float, target: int = 1) -> None:
        self.conn.mav.set_position_target_local_ned_send(0, target, 1, mavlink.MAV_FRAME_LOCAL_NED, VELOCITY_MASK,
                                                         0, 0, 0, vn, ve, vd, 0, 0, 0, 0, 0)


def mission_item(seq: int, command: int, lat_deg: float = 0.0, lon_deg: float = 0.0, alt_m: float = 0.0,
                 *params: float, mission_type: int = 0, frame: int = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                 target: int = 1) -> mavlink.MAVLink_mission_item_int_message:
    """A MISSION_ITEM_INT for vehicle ``target`` (degrees in, degE7 on the wire; alt m)."""
    p = [*params, *([0.0] * (4 - len(params)))]
    return mavlink.MAVLink_mission_item_int_message(target, 1, seq, frame, command, 0, 1, *p, round(lat_deg * 1e7),
                                                    round(lon_deg * 1e7), alt_m, mission_type)


def ned_to_lat_lon(fleet: Fleet, north_m: float, east_m: float) -> tuple[float, float]:
    """Latitude and longitude (deg) of a world NED point of ``fleet``."""
    lat, lon, _ = fleet.origin.ned_to_geodetic_scalar(north_m, east_m, 0.0)
    return lat, lon


def upload(h: FleetHarness, items: list[mavlink.MAVLink_message], mission_type: int = 0,
           i: int = 0) -> mavlink.MAVLink_message:
    """Upload ``items`` to vehicle i as a client does (COUNT, then each requested item); the
    vehicle's final MISSION_ACK."""
    replies = h.send(mavlink.MAVLink_mission_count_message(i + 1, 1, len(items), mission_type), i)
    for _ in range(len(items) + 1):
        acks = [m for m in replies if m.get_type() == "MISSION_ACK"]
        if acks:
            return acks[0]
        requests = [m for m in replies if m.get_type() == "MISSION_REQUEST_INT"]
        replies = h.send(items[requests[-1].seq], i)
    raise AssertionError("no MISSION_ACK after every item was sent")
