"""MAVProxy, a real ground station, against both personalities of the simulated autopilot:
scripted console sessions (pexpect) on free loopback ports, always stopped; MAVProxy as the
router between a vehicle and an agent (``--out``), the companion-computer topology; and
pymavlink's ``mavlogdump.py`` reading every tlog the server writes.

MAVProxy is a test-only dependency (the ``dev`` extra); these tests skip without it."""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from sitl_bridge.links import ensure_airborne, open_link
from sitl_bridge.sitl.server import SitlServer
from tests.harness.ports import free_udp_port
from tests.harness.sitl_harness import ned_to_lat_lon, running_sitl
from tests.harness.waiting import wait_until

pexpect = pytest.importorskip("pexpect")
MAVPROXY = shutil.which("mavproxy.py", path=str(Path(sys.executable).parent)) or shutil.which("mavproxy.py")
MAVLOGDUMP = shutil.which("mavlogdump.py", path=str(Path(sys.executable).parent)) or shutil.which("mavlogdump.py")
pytestmark = [pytest.mark.network, pytest.mark.timeout(300),
              pytest.mark.skipif(MAVPROXY is None, reason="MAVProxy is not installed (pip install -e .[dev])")]
TIMEOUT_S = 60  # the shared 2-core machine is slow to start MAVProxy


class Console:
    """One MAVProxy process with its console scripted through pexpect; always terminated."""

    def __init__(self, master: str, state_dir: Path, *extra: str) -> None:
        args = [f"--master={master}", "--nowait", f"--state-basedir={state_dir}", "--streamrate=10", *extra]
        self.proc = pexpect.spawn(MAVPROXY, args, encoding="utf-8", timeout=TIMEOUT_S, cwd=str(state_dir))
        self.proc.logfile_read = open(state_dir / "console.log", "w")  # noqa: SIM115 - closed in close()

    def expect(self, pattern: str, timeout_s: float = TIMEOUT_S) -> str:
        self.proc.expect(pattern, timeout=timeout_s)
        return str(self.proc.after)

    def run(self, command: str, pattern: str, timeout_s: float = TIMEOUT_S) -> str:
        self.proc.sendline(command)
        return self.expect(pattern, timeout_s)

    def close(self) -> None:
        self.proc.terminate(force=True)
        self.proc.logfile_read.close()


@pytest.fixture
def console_factory(tmp_path: Path) -> Iterator:  # type: ignore[type-arg]
    consoles: list[Console] = []

    def make(master: str, *extra: str) -> Console:
        state = tmp_path / f"mavproxy{len(consoles)}"
        state.mkdir()
        consoles.append(Console(master, state, *extra))
        return consoles[-1]

    yield make
    for console in consoles:
        console.close()


def height_m(server: SitlServer) -> float:
    return float(-server.fleet.batch.pos_ned_m[0, 2])


@pytest.mark.slow  # the ArduCopter personality: the PX4 one flies in the default suite
def test_mavproxy_flies_the_arducopter_personality(console_factory) -> None:  # type: ignore[no-untyped-def]
    port = free_udp_port()
    with running_sitl([port], speed=2.0, autopilot="ardupilot") as server:
        mp = console_factory(f"udpin:127.0.0.1:{port}")
        mp.expect("STABILIZE>")
        mp.expect(r"Received \d+ parameters")
        assert "RTL_ALT" in mp.run("param show RTL_ALT", r"RTL_ALT\s+1500")
        mp.proc.sendline("param set RTL_ALT 1200")
        wait_until(lambda: server.fleet.autopilots[0].params["RTL_RETURN_ALT"] == 12.0, 30, "RTL_ALT set to 12 m")
        # MAVProxy asked for streams with REQUEST_DATA_STREAM: positions now flow
        wait_until(lambda: server.vehicles[0].sent_by_msgid[33] > 10, 30, "GLOBAL_POSITION_INT streamed")
        mp.run("mode loiter", "LOITER>")
        mp.run("mode guided", "GUIDED>")
        mp.run("arm throttle", "COMPONENT_ARM_DISARM: ACCEPTED")
        mp.run("takeoff 8", "NAV_TAKEOFF: ACCEPTED")
        wait_until(lambda: height_m(server) > 7.7, 60, "the climb to 8 m above home")
        assert server.fleet.autopilots[0].state.armed and "GUIDED>" in mp.run("mode guided", "GUIDED>")
        mp.run("mode brake", "BRAKE>")
        mp.run("rtl", "RTL>")
        wait_until(lambda: not server.fleet.autopilots[0].state.armed, 120, "RTL to land and disarm")
        north, east = server.fleet.batch.pos_ned_m[0, :2]
        home = server.fleet.autopilots[0].config.home_ned_m
        assert math.hypot(north - home[0], east - home[1]) < 1.0
        mp.run("mode guided", "GUIDED>")
        mp.run("arm throttle", "COMPONENT_ARM_DISARM: ACCEPTED")
        mp.run("takeoff 5", "NAV_TAKEOFF: ACCEPTED")
        wait_until(lambda: height_m(server) > 4.7, 60, "the second climb")
        mp.run("mode land", "LAND>")
        wait_until(lambda: not server.fleet.autopilots[0].state.armed, 60, "LAND to disarm")


def test_mavproxy_flies_the_px4_personality(console_factory) -> None:  # type: ignore[no-untyped-def]
    port = free_udp_port()
    with running_sitl([port], speed=2.0) as server:
        mp = console_factory(f"udpin:127.0.0.1:{port}")
        mp.expect(r"Received \d+ parameters")
        mp.run("param show MIS_TAKEOFF_ALT", r"MIS_TAKEOFF_ALT\s+2\.5")
        mp.proc.sendline("param set MIS_TAKEOFF_ALT 6")
        wait_until(lambda: server.fleet.autopilots[0].params["MIS_TAKEOFF_ALT"] == 6.0, 30, "MIS_TAKEOFF_ALT set")
        mp.run("arm throttle", "COMPONENT_ARM_DISARM: ACCEPTED")
        mp.run("takeoff 10", "NAV_TAKEOFF: ACCEPTED")  # param7 10 m AMSL is below home: PX4 takes its minimum
        wait_until(lambda: height_m(server) > 5.7, 60, "the climb to MIS_TAKEOFF_ALT")
        assert "Using minimum takeoff altitude: 6.00 m" in server.fleet.autopilots[0].state.texts
        # MAVProxy's rtl and mode commands are ArduPilot's (for PX4 "mode RTL" fails to parse): the raw command
        mp.run("long NAV_RETURN_TO_LAUNCH 0 0 0 0 0 0 0", "RTL>")
        wait_until(lambda: not server.fleet.autopilots[0].state.armed, 120, "RTL to land and disarm")


def write_qgc_wpl(path: Path, rows: list[tuple[int, int, float, float, float, float]]) -> Path:
    """A QGC WPL 110 file (MAVProxy's ``wp load`` / ``fence load`` format) of ``rows``:
    (frame, command, param1, lat_deg, lon_deg, alt_m), numbered from 0, none marked current."""
    lines = ["QGC WPL 110"]
    for seq, (frame, command, param1, lat, lon, alt) in enumerate(rows):
        lines.append("\t".join(str(v) for v in (seq, 0, frame, command, param1, 0, 0, 0,
                                                  f"{lat:.8f}", f"{lon:.8f}", alt, 1)))
    path.write_text("\n".join(lines) + "\n")
    return path


def test_mavproxy_loads_a_mission_and_the_px4_personality_flies_it(console_factory, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """``wp load`` of a QGC WPL 110 file (takeoff, two waypoints, land; heights above home),
    then MISSION_START: every item is reached in order and the vehicle lands and disarms."""
    port = free_udp_port()
    with running_sitl([port], speed=2.0) as server:
        ap = server.fleet.autopilots[0]
        n0, e0 = ap.config.home_ned_m[0], ap.config.home_ned_m[1]
        rel, takeoff, waypoint, land = 3, 22, 16, 21  # MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV_CMD_NAV_*
        plan = write_qgc_wpl(tmp_path / "square.waypoints", [
            (rel, takeoff, 0.0, *ned_to_lat_lon(server.fleet, n0, e0), 5.0),
            (rel, waypoint, 0.0, *ned_to_lat_lon(server.fleet, n0 + 10.0, e0), 5.0),
            (rel, waypoint, 0.0, *ned_to_lat_lon(server.fleet, n0 + 10.0, e0 + 10.0), 5.0),
            (rel, land, 0.0, *ned_to_lat_lon(server.fleet, n0 + 10.0, e0 + 10.0), 0.0)])
        mp = console_factory(f"udpin:127.0.0.1:{port}")
        mp.expect(r"Received \d+ parameters")
        mp.run(f"wp load {plan}", "Sent all 4 waypoints")
        wait_until(lambda: server.vehicles[0].handler.missions.state == "idle" and ap.mission_run is not None
                   and ap.mission_run.total == 4, 30, "the 4 items stored")
        mp.run("arm throttle", "COMPONENT_ARM_DISARM: ACCEPTED")
        mp.run("long MISSION_START 0 0 0 0 0 0 0", "MISSION_START: ACCEPTED")
        wait_until(lambda: ap.mission_run.reached >= 2, 120, "the second waypoint reached")
        north, east = server.fleet.batch.pos_ned_m[0, :2]
        assert math.hypot(north - n0 - 10.0, east - e0 - 10.0) < 2.5 and abs(height_m(server) - 5.0) < 1.0
        wait_until(lambda: not ap.state.armed, 120, "landed at the last item and disarmed")
        assert ap.mission_run.reached == 3 and server.vehicles[0].sent_by_msgid[46] >= 4  # MISSION_ITEM_REACHED
        assert server.vehicles[0].sent_by_msgid[42] > 0  # MISSION_CURRENT


@pytest.mark.slow
def test_mavproxy_loads_a_mission_and_the_arducopter_personality_flies_it_in_auto(console_factory,  # type: ignore[no-untyped-def]
                                                                                     tmp_path: Path) -> None:
    """ArduCopter's way: ``wp load`` (item 0 home, then takeoff, two waypoints, land), take off
    in GUIDED, ``mode auto``: items 1..4 are reached in order and the vehicle lands and disarms."""
    port = free_udp_port()
    with running_sitl([port], speed=2.0, autopilot="ardupilot") as server:
        ap = server.fleet.autopilots[0]
        n0, e0 = ap.config.home_ned_m[0], ap.config.home_ned_m[1]
        rel, takeoff, waypoint, land = 3, 22, 16, 21  # MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV_CMD_NAV_*
        plan = write_qgc_wpl(tmp_path / "square.waypoints", [
            (0, waypoint, 0.0, *ned_to_lat_lon(server.fleet, n0, e0), 0.0),  # home, as MAVProxy saves it
            (rel, takeoff, 0.0, 0.0, 0.0, 5.0),
            (rel, waypoint, 0.0, *ned_to_lat_lon(server.fleet, n0 + 10.0, e0), 5.0),
            (rel, waypoint, 0.0, *ned_to_lat_lon(server.fleet, n0 + 10.0, e0 + 10.0), 5.0),
            (rel, land, 0.0, *ned_to_lat_lon(server.fleet, n0 + 10.0, e0 + 10.0), 0.0)])
        mp = console_factory(f"udpin:127.0.0.1:{port}")
        mp.expect("STABILIZE>")
        mp.expect(r"Received \d+ parameters")
        mp.run("mode auto", "Mode change to AUTO failed")  # no mission yet (ModeAuto::init)
        mp.run(f"wp load {plan}", "Sent all 5 waypoints")
        wait_until(lambda: server.vehicles[0].handler.missions.state == "idle" and ap.mission_run is not None
                   and ap.mission_run.total == 5, 30, "the 5 items stored")
        mp.run("mode guided", "GUIDED>")
        mp.run("arm throttle", "COMPONENT_ARM_DISARM: ACCEPTED")
        mp.run("takeoff 5", "NAV_TAKEOFF: ACCEPTED")
        wait_until(lambda: height_m(server) > 4.7, 60, "the climb in GUIDED")
        mp.run("mode auto", "AUTO>")
        wait_until(lambda: ap.mission_run.reached >= 3, 120, "the second waypoint reached")
        north, east = server.fleet.batch.pos_ned_m[0, :2]
        assert math.hypot(north - n0 - 10.0, east - e0 - 10.0) < 2.5 and abs(height_m(server) - 5.0) < 1.0
        wait_until(lambda: not ap.state.armed, 120, "landed at the last item and disarmed")
        assert ap.mission_run.reached == 4 and server.vehicles[0].sent_by_msgid[46] >= 4  # MISSION_ITEM_REACHED


@pytest.mark.parametrize("autopilot", ["px4", pytest.param("ardupilot", marks=pytest.mark.slow)])
def test_mavproxy_uploads_a_fence_polygon(console_factory, tmp_path: Path, autopilot: str) -> None:  # type: ignore[no-untyped-def]
    """``fence load`` of a 4-vertex inclusion polygon (QGC WPL 110): it becomes the vehicle's
    geofence (inside allowed, outside a breach), and downloads back with ``fence list``."""
    port = free_udp_port()
    with running_sitl([port], speed=2.0, autopilot=autopilot) as server:
        ap = server.fleet.autopilots[0]
        n0, e0 = ap.config.home_ned_m[0], ap.config.home_ned_m[1]
        vertex = 5001  # MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, param1 the vertex count
        corners = [(n0 - 20.0, e0 - 20.0), (n0 + 20.0, e0 - 20.0), (n0 + 20.0, e0 + 20.0), (n0 - 20.0, e0 + 20.0)]
        fence = write_qgc_wpl(tmp_path / "square.fence", [(0, vertex, 4.0, *ned_to_lat_lon(server.fleet, n, e), 0.0)
                                                           for n, e in corners])
        mp = console_factory(f"udpin:127.0.0.1:{port}")
        mp.expect(r"Received \d+ parameters")
        mp.run(f"fence load {fence}", "Sent all 4 fence items")
        wait_until(lambda: len(ap.geofence.zones) == 1, 30, "the polygon stored as the geofence")
        (zone,) = ap.geofence.zones
        assert zone.inclusion and len(zone.vertices_ne_m) == 4
        assert ap.geofence.violation(n0, e0) is None and ap.geofence.violation(n0 + 30.0, e0) is not None
        mp.run("fence list", "Requesting 4 fence items")


@pytest.mark.parametrize("autopilot", ["px4", pytest.param("ardupilot", marks=pytest.mark.slow)])
def test_mavproxy_routes_between_a_vehicle_and_an_agent(console_factory, autopilot: str) -> None:  # type: ignore[no-untyped-def]
    """The companion-computer topology: the vehicle talks to MAVProxy, which forwards to the
    agent's link (``--out``); the agent's flight still completes."""
    vehicle_port, agent_port = free_udp_port(), free_udp_port()
    # real time: PX4's unasked 50 Hz streams through MAVProxy (Python) must keep up on a shared machine
    with running_sitl([vehicle_port], speed=1.0, autopilot=autopilot) as server:
        mp = console_factory(f"udpin:127.0.0.1:{vehicle_port}", f"--out=udp:127.0.0.1:{agent_port}")
        mp.expect(r"(STABILIZE|MANUAL|AUTO|LOITER|HOLD)\S*>")
        link = open_link("pymavlink", f"udpin://127.0.0.1:{agent_port}", connect_timeout_s=TIMEOUT_S)
        try:
            link.wait_healthy(TIMEOUT_S)
            ensure_airborne(link, altitude_m=6.0)
            north0 = float(server.fleet.batch.pos_ned_m[0, 0])
            link.start_offboard((2.0, 0.0, 0.0))
            wait_until(lambda: server.fleet.batch.pos_ned_m[0, 0] > north0 + 6.0, 60, "6 m north through the router")
            link.hold()
            link.land(timeout_s=90)
        finally:
            link.close()
        wait_until(lambda: not server.fleet.autopilots[0].state.armed, 30, "disarmed after landing")


@pytest.mark.skipif(MAVLOGDUMP is None, reason="pymavlink's mavlogdump.py is not installed")
@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_mavlogdump_reads_every_tlog_the_server_writes(tmp_path: Path, autopilot: str) -> None:
    ports = [free_udp_port(), free_udp_port()]
    with running_sitl(ports, speed=4.0, autopilot=autopilot, tlog_dir=tmp_path) as server:
        wait_until(lambda: all(v.sent_by_msgid[0] >= 3 for v in server.vehicles), 30, "three heartbeats each")
    tlogs = sorted(tmp_path.glob("*.tlog"))
    assert [p.name for p in tlogs] == ["vehicle1.tlog", "vehicle2.tlog"]
    for tlog in tlogs:
        dump = subprocess.run([sys.executable, MAVLOGDUMP, "--types", "HEARTBEAT", str(tlog)],  # type: ignore[list-item]
                              check=True, capture_output=True, text=True, timeout=60)
        beats = [line for line in dump.stdout.splitlines() if "HEARTBEAT" in line]
        assert len(beats) >= 2, dump.stdout[-500:]
        assert all(f"autopilot : {3 if autopilot == 'ardupilot' else 12}," in line for line in beats), beats[0]
