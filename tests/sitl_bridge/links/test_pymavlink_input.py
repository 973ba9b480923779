"""The pymavlink link's reader against hostile input on real loopback UDP: each datagram is
parsed on its own, malformed frames are dropped and counted, and the link keeps working."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl_bridge.links import LinkError
from sitl_bridge.links.pymavlink_link import PymavlinkLink
from sitl_bridge.mavlink.urls import parse_link_url
from tests.harness.ports import free_udp_port
from tests.harness.waiting import wait_until

pytestmark = pytest.mark.network

PX4_HOLD = (4 << 16) | (3 << 24)


class Vehicle:
    """A raw UDP peer that encodes with pymavlink as system 1 / component 1."""

    def __init__(self, link_port: int, autopilot: int = mavlink.MAV_AUTOPILOT_PX4, sysid: int = 1) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.dest = ("127.0.0.1", link_port)
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1)
        self.autopilot = autopilot

    def frame(self, msg: mavlink.MAVLink_message) -> bytes:
        data = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        return bytes(data)

    def heartbeat(self, custom_mode: int = PX4_HOLD, armed: bool = False) -> bytes:
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
        return self.frame(mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_QUADROTOR, self.autopilot, base, custom_mode, mavlink.MAV_STATE_STANDBY, 3))

    def local_position(self, north: float, east: float, down: float) -> bytes:
        return self.frame(mavlink.MAVLink_local_position_ned_message(0, north, east, down, 0.0, 0.0, 0.0))

    def send(self, data: bytes) -> None:
        self.sock.sendto(data, self.dest)

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def port_and_link() -> Iterator[tuple[int, PymavlinkLink]]:
    port = free_udp_port()
    link = PymavlinkLink(parse_link_url(f"udpin://127.0.0.1:{port}"))
    try:
        yield port, link
    finally:
        link.close()


def connect_in_background(link: PymavlinkLink, timeout_s: float) -> tuple[threading.Thread, list[BaseException]]:
    errors: list[BaseException] = []

    def run() -> None:
        try:
            link.connect(timeout_s)
        except BaseException as exc:
            errors.append(exc)

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread, errors


def test_truncated_frame_does_not_swallow_the_next_datagram(port_and_link: tuple[int, PymavlinkLink]) -> None:
    port, link = port_and_link
    vehicle = Vehicle(port)
    try:
        thread, errors = connect_in_background(link, 10.0)
        hb = vehicle.heartbeat()
        # The reader binds asynchronously: resend the pair until one full heartbeat gets in.
        deadline = time.monotonic() + 10.0
        while thread.is_alive() and time.monotonic() < deadline:
            vehicle.send(hb[:-5])  # a frame cut short: its missing bytes must not come from the next datagram
            vehicle.send(hb)
            thread.join(0.05)
        assert not errors and not thread.is_alive(), errors
        # The reader may have bound between a cut frame and its whole twin: send pairs until a
        # cut one is counted too, then the whole one after it must still have been taken.
        wait_until(lambda: (vehicle.send(hb[:-5]), vehicle.send(hb), link.rejects.get("truncated", 0) >= 1)[-1],
                   10.0, "a truncated frame to be counted")
        assert link.telemetry().system_id == 1
        assert link.telemetry().flight_mode == "HOLD"
    finally:
        vehicle.close()


def test_garbage_is_counted_and_the_link_keeps_working(port_and_link: tuple[int, PymavlinkLink]) -> None:
    port, link = port_and_link
    vehicle = Vehicle(port)
    rng = np.random.default_rng(7)
    try:
        thread, errors = connect_in_background(link, 10.0)
        wait_until(lambda: (vehicle.send(vehicle.heartbeat()), not thread.is_alive())[1], 10.0, "connected")
        assert not errors, errors
        good = vehicle.local_position(1.0, 2.0, -3.0)
        bad_crc = bytearray(good)
        bad_crc[-1] ^= 0xFF
        lying = bytearray(good)
        lying[1] = 200  # payload length far beyond the datagram
        for _ in range(300):
            vehicle.send(rng.integers(0, 256, int(rng.integers(0, 300)), dtype=np.uint8).tobytes())
        for data in (bytes(bad_crc), bytes(lying), b"\xfd", b"\xfe\x00", b""):
            vehicle.send(data)
        # A lying frame first in the datagram: the good one after it must survive. (Re-sent
        # until it arrives: the kernel may drop datagrams while the flood above is read.)
        wait_until(lambda: (vehicle.send(bytes(lying) + good), link.telemetry().has_position)[1], 10.0,
                   "the good LOCAL_POSITION_NED behind a lying frame")
        np.testing.assert_allclose(link.telemetry().position_ned_m, [1.0, 2.0, -3.0])
        wait_until(lambda: (vehicle.send(vehicle.heartbeat(armed=True)), link.telemetry().armed)[1], 10.0,
                   "a heartbeat after the garbage")
        rejects = link.rejects
        assert rejects.get("bad_data", 0) > 0, rejects
        assert rejects.get("handler_error", 0) == 0, rejects
    finally:
        vehicle.close()


def test_ardupilot_heartbeat_selects_the_arducopter_personality(port_and_link: tuple[int, PymavlinkLink]) -> None:
    port, link = port_and_link
    vehicle = Vehicle(port, autopilot=mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA)
    try:
        thread, errors = connect_in_background(link, 10.0)
        wait_until(lambda: (vehicle.send(vehicle.heartbeat(custom_mode=4)), not thread.is_alive())[1], 10.0,
                   "connected")
        assert not errors, errors
        snapshot = link.telemetry()
        assert (snapshot.autopilot, snapshot.flight_mode) == ("ardupilot", "GUIDED")
    finally:
        vehicle.close()


def test_heartbeats_of_other_systems_are_ignored(port_and_link: tuple[int, PymavlinkLink]) -> None:
    port, _ = port_and_link
    link = PymavlinkLink(parse_link_url(f"udpin://127.0.0.1:{port}"), system_id=2)
    other, ground_station = Vehicle(port, sysid=1), Vehicle(port, autopilot=mavlink.MAV_AUTOPILOT_INVALID, sysid=2)
    try:
        thread, errors = connect_in_background(link, 1.5)
        while thread.is_alive():
            other.send(other.heartbeat())
            ground_station.send(ground_station.heartbeat())
            thread.join(0.05)
        assert len(errors) == 1 and isinstance(errors[0], LinkError)
        assert "system id 2" in str(errors[0])
    finally:
        link.close()
        other.close()
        ground_station.close()


class TcpVehicle:
    """A TCP server that accepts one client and sends it a HEARTBEAT every 0.1 s."""

    def __init__(self) -> None:
        self.listener = socket.create_server(("127.0.0.1", 0))
        self.port = self.listener.getsockname()[1]
        self.mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self.received = bytearray()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        self.listener.settimeout(0.1)
        while not self._stop.is_set():
            try:
                client, _ = self.listener.accept()
            except TimeoutError:
                continue
            client.settimeout(0.1)
            with client:
                while not self._stop.is_set():
                    hb = mavlink.MAVLink_heartbeat_message(
                        mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4,
                        mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, PX4_HOLD, mavlink.MAV_STATE_STANDBY, 3)
                    try:
                        client.sendall(hb.pack(self.mav))
                        self.received += client.recv(4096)
                    except TimeoutError:
                        continue
                    except OSError:
                        break

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        self.listener.close()


@pytest.mark.parametrize("backend", ["pymavlink", "mavsdk"])
def test_tcp_url_connects_both_backends(backend: str) -> None:
    from sitl_bridge.links import open_link

    vehicle = TcpVehicle()
    link = None
    try:
        link = open_link(backend, f"tcpout://127.0.0.1:{vehicle.port}", connect_timeout_s=10.0)
        snapshot = link.telemetry()
        assert (snapshot.system_id, snapshot.flight_mode) == (1, "HOLD")
        assert link.link_alive()
        wait_until(lambda: len(vehicle.received) > 0, 10.0, "the link to send its own frames over TCP")
    finally:
        if link is not None:
            link.close()
        vehicle.close()
