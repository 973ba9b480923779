"""Both autopilot link backends against the real simulated autopilot (``swarmsearch sitl``,
a subprocess on loopback UDP): fly, hold, land, reconnect to a vehicle in the air, detect a
lost link, and sign with pymavlink."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from sim.scenario import load_scenario
from sitl_bridge.links import AutopilotLink, LinkError, ensure_airborne, open_link
from sitl_bridge.mavlink.signing import generate_key, write_key_file
from sitl_bridge.swarm.argv import sitl_argv
from sitl_bridge.swarm.processes import python_module_argv
from tests.harness.ports import free_udp_port
from tests.harness.waiting import wait_until

pytestmark = pytest.mark.network

REPO = Path(__file__).resolve().parents[3]
BACKENDS = ("mavsdk", "pymavlink")
SPEED = 4.0  # simulated seconds per wall second: keeps takeoff and landing short
PAPER = load_scenario("paper")
ALTITUDE_M = PAPER.uav.starts[0][2] * PAPER.space.meters_per_unit  # the scenario's flight altitude (20 m)
GCS_SYSID = 245


class Sitl:
    """``swarmsearch sitl`` subprocesses; every one started is killed at teardown."""

    def __init__(self, log_dir: Path) -> None:
        self.log_dir = log_dir
        self.procs: list[subprocess.Popen[bytes]] = []

    def start(self, port: int, *extra: str) -> subprocess.Popen[bytes]:
        log_file = open(self.log_dir / f"sitl-{len(self.procs)}.log", "wb")  # noqa: SIM115 - closed with the process
        cmd = python_module_argv(sitl_argv(scenario="paper", vehicles=1, speed=SPEED, base_port=port,
                                           target_host="127.0.0.1", bind_host="127.0.0.1", bind_base_port=0,
                                           gcs_bind_base_port=0, extra=extra), verbose=1)
        proc = subprocess.Popen(cmd, cwd=REPO, stdout=log_file, stderr=subprocess.STDOUT)
        log_file.close()
        self.procs.append(proc)
        return proc

    def stop_all(self) -> None:
        for proc in self.procs:
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
        for proc in self.procs:
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=10)

    def logs(self) -> str:
        return "\n".join(p.read_text(errors="replace")[-3000:] for p in sorted(self.log_dir.glob("sitl-*.log")))


@pytest.fixture
def sitl(tmp_path: Path) -> Iterator[Sitl]:
    servers = Sitl(tmp_path)
    try:
        yield servers
    finally:
        servers.stop_all()


@pytest.fixture
def links() -> Iterator[list[AutopilotLink]]:
    """Links the test opens; all closed at teardown, before the servers stop."""
    opened: list[AutopilotLink] = []
    try:
        yield opened
    finally:
        for link in opened:
            link.close()


def connect(links: list[AutopilotLink], backend: str, port: int, **kwargs: object) -> AutopilotLink:
    link = open_link(backend, f"udpin://127.0.0.1:{port}", connect_timeout_s=30.0, **kwargs)  # type: ignore[arg-type]
    links.append(link)
    return link


def fly_and_check_velocity(link: AutopilotLink) -> None:
    """Offboard at 2 m/s north, 1 m/s east: the vehicle goes that way and holds altitude.
    (Each call flies about 12 m north and 6 m east from the start at 10 m, 10 m: inside the
    scenario's 140 m geofence.)"""
    link.start_offboard((0.0, 0.0, 0.0))
    assert link.offboard_active()
    start = link.telemetry().position_ned_m
    link.set_velocity_ned(2.0, 1.0, 0.0)  # one call: the link keeps the stream going
    wait_until(lambda: link.telemetry().position_ned_m[0] - start[0] >= 12.0, 30.0,
               lambda: f"12 m flown north from {start}: {link.telemetry()}")
    now = link.telemetry()
    moved = now.position_ned_m - start
    assert moved[1] == pytest.approx(0.5 * moved[0], abs=1.5), f"moved {moved}, expected east = north/2"
    assert abs(moved[2]) < 1.0, f"altitude not held: moved {moved}"
    np.testing.assert_allclose(now.velocity_ned_m_s, [2.0, 1.0, 0.0], atol=0.3)
    assert now.flight_mode == "OFFBOARD", "offboard was lost while the link streamed setpoints"


@pytest.mark.parametrize("backend", ["mavsdk", pytest.param("pymavlink", marks=pytest.mark.slow)])
def test_fly_hold_reconnect_airborne_land(backend: str, sitl: Sitl, links: list[AutopilotLink]) -> None:
    port = free_udp_port()
    sitl.start(port)
    link = connect(links, backend, port)
    link.wait_healthy(30.0)
    assert not link.is_airborne()
    assert ensure_airborne(link, ALTITUDE_M) is True
    up = link.telemetry()
    assert up.armed and up.in_air
    assert -up.position_ned_m[2] == pytest.approx(ALTITUDE_M, abs=1.0)

    fly_and_check_velocity(link)
    link.hold()
    link.telemetry()
    wait_until(lambda: float(np.linalg.norm(link.telemetry().velocity_ned_m_s)) < 0.3, 20.0, "stopped in Hold")
    assert link.telemetry().flight_mode == "HOLD" and not link.offboard_active()
    link.close()

    # An agent restarted mid-mission, with either backend, finds the vehicle in the air.
    other = BACKENDS[1 - BACKENDS.index(backend)]
    for again in (backend, other):
        relink = connect(links, again, port)
        relink.wait_healthy(30.0)
        before = relink.telemetry()
        assert relink.is_airborne()
        assert ensure_airborne(relink, ALTITUDE_M) is False
        after = relink.telemetry()
        assert after.flight_mode == "HOLD", "ensure_airborne changed the mode of a flying vehicle"
        assert after.armed and abs(after.position_ned_m[2] - before.position_ned_m[2]) < 0.5
        if again == backend:
            relink.return_to_launch()
            wait_until(lambda link=relink: link.telemetry().flight_mode == "RETURN_TO_LAUNCH", 10.0, "RTL mode")
            relink.hold()  # back to Hold before the next agent restart
            assert relink.telemetry().flight_mode == "HOLD"
        else:
            fly_and_check_velocity(relink)  # the restarted agent can command it
            relink.land(timeout_s=60.0)
            assert relink.telemetry().landed_state == "ON_GROUND"
            assert not relink.is_airborne()
        relink.close()


@pytest.mark.parametrize("backend", BACKENDS)
def test_link_loss_detected_within_3_s_and_recovered(backend: str, sitl: Sitl, links: list[AutopilotLink]) -> None:
    port = free_udp_port()
    server = sitl.start(port)
    link = connect(links, backend, port)
    events: list[tuple[float, bool]] = []
    link.on_link_change(lambda alive: events.append((time.monotonic(), alive)))
    wait_until(lambda: events[-1:] and events[-1][1], 10.0, "link reported up")
    assert link.link_alive()

    server.kill()
    killed_at = time.monotonic()
    wait_until(lambda: not events[-1][1], 10.0, "link reported lost")
    delay_s = events[-1][0] - killed_at
    assert 1.9 <= delay_s <= 3.5, f"link loss reported {delay_s:.2f} s after the server died"
    assert not link.link_alive() and not link.telemetry().link_alive

    sitl.start(port)  # the server comes back on the same port
    wait_until(lambda: events[-1][1], 30.0, "link reported up again")
    assert link.link_alive()
    link.wait_healthy(30.0)
    assert not link.is_airborne()


@pytest.mark.parametrize("backend", BACKENDS)
def test_system_id_selects_the_vehicle(backend: str, sitl: Sitl, links: list[AutopilotLink]) -> None:
    port = free_udp_port()
    sitl.start(port)
    link = connect(links, backend, port, system_id=1)
    assert link.telemetry().system_id == 1
    link.close()
    with pytest.raises(LinkError, match="system id 2"):
        open_link(backend, f"udpin://127.0.0.1:{port}", connect_timeout_s=2.0, system_id=2)


def _frames_from(tlog: Path, sysid: int, key: bytes) -> list[tuple[str, bool]]:
    """(type, signed with ``key``) of each frame ``sysid`` sent, from a server tlog."""
    os.environ["MAVLINK20"] = "1"
    from pymavlink import mavutil

    reader = mavutil.mavlink_connection(str(tlog))
    reader.setup_signing(key, sign_outgoing=False, allow_unsigned_callback=lambda _m, _id: True,
                         initial_timestamp=0)
    frames = []
    while (msg := reader.recv_msg()) is not None:
        if msg.get_type() != "BAD_DATA" and msg.get_srcSystem() == sysid:
            frames.append((msg.get_type(), msg.get_signed()))
    reader.close()
    return frames


def test_pymavlink_signs_every_frame_it_sends(sitl: Sitl, links: list[AutopilotLink], tmp_path: Path) -> None:
    key = generate_key()
    key_file = write_key_file(tmp_path / "mavlink.key", key)
    port = free_udp_port()
    sitl.start(port, "--tlog-dir", str(tmp_path / "tlogs"))
    # The simulated autopilot verifies no signatures yet and sends unsigned: accept its frames.
    link = connect(links, "pymavlink", port, signing_key_file=key_file, accept_unsigned=True)
    link.wait_healthy(30.0)
    link.arm()
    assert link.telemetry().armed
    link.close()
    sitl.stop_all()

    tlog = tmp_path / "tlogs" / "vehicle1.tlog"
    ours = _frames_from(tlog, GCS_SYSID, key)
    kinds = {kind for kind, _ in ours}
    assert {"COMMAND_LONG"} <= kinds, f"the link's commands are missing from the tlog: {kinds}"
    assert all(signed for _, signed in ours), "an outgoing frame was not signed with the key"
    wrong = _frames_from(tlog, GCS_SYSID, generate_key())
    assert wrong and not any(signed for _, signed in wrong), "frames verified with a different key"


def test_pymavlink_signing_refuses_unsigned_vehicle_frames(sitl: Sitl, tmp_path: Path) -> None:
    key_file = write_key_file(tmp_path / "mavlink.key", generate_key())
    port = free_udp_port()
    sitl.start(port)  # sends unsigned
    _wait_until_sending(port)  # the refusal, not the simulator's start-up, must fill the 2.5 s
    with pytest.raises(LinkError, match=r"waiting for an autopilot HEARTBEAT.*bad_signature"):
        open_link("pymavlink", f"udpin://127.0.0.1:{port}", connect_timeout_s=2.5, signing_key_file=key_file)


def _wait_until_sending(port: int, timeout_s: float = 60.0) -> None:
    """Block until a datagram arrives on loopback ``port`` (the simulated vehicle is up), then free the port."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", port))
        sock.settimeout(timeout_s)
        sock.recvfrom(65535)
