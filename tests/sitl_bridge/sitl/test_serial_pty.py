"""A vehicle over a serial line, as on hardware: the server's pseudo-terminal paced at a
baud rate, flown with the pymavlink and the MAVSDK link over ``serial:///dev/pts/N:BAUD``; the
streams each link asks for fit the line (bytes per second measured each way)."""

from __future__ import annotations

import logging
import os
import select
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sitl_bridge.links import ensure_airborne, open_link
from sitl_bridge.links.stream_budget import SLOW_LINK_RATES_HZ, downlink_bytes_per_s
from sitl_bridge.sitl.serial_pty import SerialPtyLink, frame_length
from tests.harness.ports import free_udp_port
from tests.harness.sitl_harness import running_sitl
from tests.harness.waiting import wait_until

log = logging.getLogger(__name__)
pytestmark = [pytest.mark.network, pytest.mark.timeout(240)]


def test_the_pty_paces_bytes_at_the_baud_rate_and_cuts_the_stream_into_frames():
    link = SerialPtyLink("test", 9600)  # 960 bytes/s
    client = os.open(link.device, os.O_RDWR | os.O_NOCTTY)
    try:
        link.send(b"\xaa" * 480)
        t0 = time.monotonic()
        got = b""
        while len(got) < 480 and time.monotonic() - t0 < 5:
            got += os.read(client, 480)
        took = time.monotonic() - t0
        assert got == b"\xaa" * 480 and 0.35 <= took <= 1.5  # half a second of the line's capacity
        link.send(b"\xbb" * 2000)  # more than QUEUE_SECONDS of capacity: dropped whole
        assert link.bytes_dropped == 2000
        heartbeat = bytes(mavlink.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3).pack(mavlink.MAVLink(None, 255, 190)))
        assert frame_length(heartbeat, 0) == len(heartbeat)
        os.write(client, b"junk" + heartbeat + heartbeat[:5])
        frames = wait_until(lambda: [f for f, _ in link.receive()] or None, 3.0, "the frames")
        while len(frames) < 2:
            frames += [f for f, _ in link.receive()]
        assert frames[:2] == [b"junk", heartbeat]  # the garbage for the decoder to count, then the frame
        os.write(client, heartbeat[5:])
        assert wait_until(lambda: [f for f, _ in link.receive()], 3.0) == [heartbeat]  # completed later
    finally:
        os.close(client)
        link.close()


@pytest.mark.parametrize(("backend", "baud"), [  # the default suite flies the narrow line with MAVSDK
    ("mavsdk", 57600), pytest.param("pymavlink", 57600, marks=pytest.mark.slow),
    pytest.param("mavsdk", 921600, marks=pytest.mark.slow), pytest.param("pymavlink", 921600, marks=pytest.mark.slow)])
def test_the_links_fly_over_the_serial_line_within_its_bandwidth(backend: str, baud: int):
    port = free_udp_port()
    with running_sitl([port], speed=1.0, serial_baud=baud) as server:  # real time: bytes/s as on hardware
        serial = server.vehicles[0].links[-1]
        assert isinstance(serial, SerialPtyLink)
        link = open_link(backend, f"serial://{serial.device}:{baud}", connect_timeout_s=40)
        try:
            link.wait_healthy(40)
            ensure_airborne(link, altitude_m=10.0)
            sent0, received0, t0 = serial.bytes_sent, serial.bytes_received, time.monotonic()
            dropped0 = serial.bytes_dropped  # PX4's default streams overflow the radio until the link's requests land
            link.start_offboard((3.0, 0.0, 0.0))
            # A measurement window of at least 4 s that holds at least 80 setpoints (20 Hz): on a slow
            # machine it simply lasts longer, so the rates below stay rates.
            wait_until(lambda: time.monotonic() - t0 >= 4.0 and serial.bytes_received - received0 >= 80 * 40,
                       60.0, "4 s of offboard flight with 80 setpoints over the serial line")
            wall = time.monotonic() - t0
            down, up = (serial.bytes_sent - sent0) / wall, (serial.bytes_received - received0) / wall
            log.warning("%s, serial %d baud: vehicle->agent %.0f B/s, agent->vehicle %.0f B/s, dropped %d bytes",
                        backend, baud, down, up, serial.bytes_dropped)
            north = link.telemetry().position_ned_m[0]
            assert link.telemetry().velocity_ned_m_s[0] == pytest.approx(3.0, abs=0.5)
            capacity = baud / 10
            assert down < 0.5 * capacity and up < 0.5 * capacity  # the requested streams fit the line
            assert up > 500  # 20 Hz setpoints are getting through
            assert serial.bytes_dropped == dropped0  # nothing dropped while flying
            if baud < 460_800:
                assert downlink_bytes_per_s(SLOW_LINK_RATES_HZ) < 0.25 * capacity
            link.hold()
            link.land(timeout_s=60)
            assert link.telemetry().position_ned_m[0] > north - 1.0
        finally:
            link.close()


def test_px4_thins_its_own_streams_to_a_57600_line_as_mavlink_main_does():
    """No client asks for anything: PX4's default streams (about 9 kB/s of position and attitude
    at 50 Hz) would overflow a 5760 B/s radio. The server thins them as PX4's MAVLink module does
    (``update_rate_mult`` to half the line's bytes), so nothing is dropped, heartbeats keep their
    rate and position still flows."""
    baud = 57600
    with running_sitl([free_udp_port()], speed=1.0, serial_baud=baud) as server:
        serial = server.vehicles[0].links[-1]
        assert isinstance(serial, SerialPtyLink)
        schedule = server.vehicles[0].schedule
        assert 0.0 < schedule.rate_mult < 1.0
        fd = os.open(serial.device, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        parser = mavlink.MAVLink(None)
        parser.robust_parsing = True
        counts: dict[str, int] = {}

        def read_some() -> int:
            try:
                data = os.read(fd, 4096)
            except BlockingIOError:
                return 0
            for msg in parser.parse_buffer(data) or []:
                counts[msg.get_type()] = counts.get(msg.get_type(), 0) + 1
            return len(data)

        try:
            wait_until(lambda: read_some() >= 0 and counts.get("HEARTBEAT", 0) >= 1, 20.0, "a first heartbeat")
            counts.clear()
            got, dropped0, t0 = 0, serial.bytes_dropped, time.monotonic()

            def window_done() -> bool:
                # At least 5 s of the line, and long enough for the streams the assertions
                # count (a slow machine runs the server slower: the window grows, the rate
                # bound below still holds); select() waits for bytes instead of sleeping.
                nonlocal got
                if select.select([fd], [], [], 0.1)[0]:
                    got += read_some()
                return (time.monotonic() - t0 >= 5.0 and counts.get("HEARTBEAT", 0) >= 3
                        and min(counts.get("GLOBAL_POSITION_INT", 0), counts.get("LOCAL_POSITION_NED", 0)) >= 25)

            wait_until(window_done, 60.0, lambda: f"5 s of the line with 3 heartbeats and 25 positions ({counts})",
                       interval_s=0.0)
            wall = time.monotonic() - t0
        finally:
            os.close(fd)
        rate = got / wall
        log.warning("57600 baud, no requests: %.0f B/s from the vehicle, rate_mult %.3f, counts %s",
                    rate, schedule.rate_mult, counts)
        assert rate < 0.6 * baud / 10  # PX4's data rate is half the line; a little slack for the window's edges
        assert serial.bytes_dropped == dropped0, "the thinned streams fit the line: nothing dropped"
        assert counts.get("HEARTBEAT", 0) >= 3  # the constant-rate stream keeps its 1 Hz (5 s window)
        assert counts.get("GLOBAL_POSITION_INT", 0) >= 5 * 5 and counts.get("LOCAL_POSITION_NED", 0) >= 5 * 5
