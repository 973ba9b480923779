"""Hardware-in-the-loop guards of ``swarmsearch agent``: --arm consent for real vehicles, the
geofence around home, and refusal when the vehicle is not where the scenario says."""

from __future__ import annotations

import dataclasses
import re
import signal
import subprocess
from pathlib import Path

import numpy as np
import pytest

from sim.geo import GeoOrigin
from sim.scenario import load_scenario, scenario_text
from sitl_bridge.agent.decision import safety_config_for
from sitl_bridge.agent.hil import (
    HomeCheckedLink,
    VehicleMismatchError,
    check_arm_consent,
    check_vehicle_position,
    fenced_safety_config,
    home_ned_m,
    vehicle_is_real,
)
from sitl_bridge.agent.safety import apply_safety
from sitl_bridge.links.base import VehicleTelemetry
from sitl_bridge.mavlink.urls import parse_link_url
from sitl_bridge.swarm.ports import free_udp_block
from sitl_bridge.swarm.tlogs import read_tlog
from tests.harness.swarm_harness import REPO, kill_tree, paper_policy, start, swarm_cli

PAPER = load_scenario("paper")


@pytest.mark.parametrize(("url", "real"), [
    ("udpin://0.0.0.0:14540", False), ("udpin://127.0.0.1:14541", False), ("udpout://127.0.0.1:14580", False),
    ("udpin://localhost:14540", False), ("udpin://192.168.1.5:14540", True), ("udpout://10.0.0.2:14550", True),
    ("tcpout://127.0.0.1:5760", True), ("tcpout://192.168.1.10:5760", True),
    ("serial:///dev/ttyUSB0:57600", True), ("serial_flowcontrol:///dev/ttyACM0:921600", True),
])
def test_which_urls_are_real_vehicles(url: str, real: bool) -> None:
    assert vehicle_is_real(parse_link_url(url)) is real
    assert vehicle_is_real(parse_link_url(url), force_real=True) is True


def test_arming_a_real_vehicle_needs_arm_or_dry_run() -> None:
    with pytest.raises(ValueError, match="--arm"):
        check_arm_consent(parse_link_url("serial:///dev/ttyUSB0:57600"), arm=False, dry_run=False)
    with pytest.raises(ValueError, match="--real-vehicle"):
        check_arm_consent(parse_link_url("udpin://0.0.0.0:14540"), arm=False, dry_run=False, force_real=True)
    check_arm_consent(parse_link_url("serial:///dev/ttyUSB0:57600"), arm=True, dry_run=False)
    check_arm_consent(parse_link_url("serial:///dev/ttyUSB0:57600"), arm=False, dry_run=True)
    check_arm_consent(parse_link_url("udpin://0.0.0.0:14540"), arm=False, dry_run=False)


def test_agent_cli_arm_refusal_message(tmp_path: Path) -> None:
    policy = paper_policy(tmp_path.parent)
    result = subprocess.run(swarm_cli("agent", "--uav", "0", "--scenario", "paper", "--policy", policy,
                                      "--connect", "serial:///dev/ttyUSB0:57600"),
                            cwd=REPO, check=False, capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert "refusing to arm a real vehicle without --arm" in result.stderr


def test_geofence_is_a_box_around_home_inside_the_scenario_fence() -> None:
    base = safety_config_for(PAPER)
    fenced = fenced_safety_config(base, PAPER, 0, 40.0)
    home = home_ned_m(PAPER, 0)  # (10, 10, 0) m: UAV 0 starts 10 m from the corner
    assert fenced.fence_min_ned == pytest.approx((0.0, 0.0, -30.0))  # cut by the scenario box
    assert fenced.fence_max_ned == pytest.approx((home[0] + 40, home[1] + 40, 0.0))
    # at the fence's north edge, a northward command is zeroed; southward is allowed
    at_edge = np.array([home[0] + 39.5, 20.0, -20.0])
    north = apply_safety(at_edge, np.array([4.0, 0.0, 0.0]), [], [], fenced)
    assert "geofence" in north.fired and north.vel_ned_m_s[0] == 0.0
    south = apply_safety(at_edge, np.array([-4.0, 0.0, 0.0]), [], [], fenced)
    assert south.fired == [] and south.vel_ned_m_s[0] == -4.0
    with pytest.raises(ValueError, match="takes off to 20 m"):
        fenced_safety_config(base, PAPER, 0, 15.0)
    with pytest.raises(ValueError, match="positive"):
        fenced_safety_config(base, PAPER, 0, -1.0)


def test_vehicle_position_must_match_the_scenario() -> None:
    origin = GeoOrigin(PAPER.home.lat_deg, PAPER.home.lon_deg, PAPER.home.alt_m)
    home = home_ned_m(PAPER, 2)
    lat, lon, _ = origin.ned_to_geodetic(home)
    check_vehicle_position(PAPER, 2, lat, lon, home, airborne=False, max_offset_m=15.0)
    far_lat, far_lon, _ = origin.ned_to_geodetic(home + np.array([0.0, 40.0, 0.0]))
    with pytest.raises(VehicleMismatchError, match=r"GPS fix .* is 40 m from"):
        check_vehicle_position(PAPER, 2, far_lat, far_lon, home, airborne=False, max_offset_m=15.0)
    # the local origin is the vehicle's own business (issue 14): only the GPS fix is checked on the ground
    check_vehicle_position(PAPER, 2, lat, lon, np.zeros(3), airborne=False, max_offset_m=15.0)
    with pytest.raises(VehicleMismatchError, match="no GPS position"):
        check_vehicle_position(PAPER, 2, float("nan"), float("nan"), home, airborne=False, max_offset_m=15.0)
    check_vehicle_position(PAPER, 2, far_lat, far_lon, np.array([70.0, 70.0, -20.0]), airborne=True, max_offset_m=15)
    with pytest.raises(VehicleMismatchError, match="outside scenario"):
        check_vehicle_position(PAPER, 2, lat, lon, np.array([500.0, 70.0, -20.0]), airborne=True, max_offset_m=15)


class FixedLink:
    """A link stand-in that reports fixed telemetry (the frame logic has no I/O of its own)."""

    def __init__(self, telemetry: VehicleTelemetry) -> None:
        self.t = telemetry
        self.commands: list[tuple[float, float, float]] = []

    def wait_healthy(self, timeout_s: float = 30.0) -> None:
        pass

    def telemetry(self) -> VehicleTelemetry:
        return self.t

    def set_velocity_ned(self, vn: float, ve: float, vd: float, yaw_deg: float | None = None) -> None:
        self.commands.append((vn, ve, vd))


@pytest.mark.parametrize("local_origin_in_scenario_m", [(0.0, 0.0, 0.0), (10.0, 30.0, 0.0), (-250.0, 75.5, -3.0)])
def test_the_agent_places_a_vehicle_from_its_global_position_whatever_its_local_origin(
        local_origin_in_scenario_m: tuple[float, float, float]) -> None:
    origin = GeoOrigin(PAPER.home.lat_deg, PAPER.home.lon_deg, PAPER.home.alt_m)
    start = home_ned_m(PAPER, 1)  # where the scenario puts UAV 1, scenario frame
    lat, lon, alt = origin.ned_to_geodetic(start)
    local = start - np.asarray(local_origin_in_scenario_m)  # the vehicle's own estimator frame
    link = FixedLink(VehicleTelemetry(position_ned_m=local, velocity_ned_m_s=np.array([1.0, 2.0, 0.0]),
                                      lat_deg=lat, lon_deg=lon, alt_amsl_m=alt))
    checked = HomeCheckedLink(link, PAPER, 1, max_offset_m=15.0)  # type: ignore[arg-type]
    assert checked.telemetry().position_ned_m == pytest.approx(local)  # raw until checked
    checked.wait_healthy()
    assert checked.frame is not None
    assert checked.telemetry().position_ned_m == pytest.approx(start, abs=0.05)
    link.t = dataclasses.replace(link.t, position_ned_m=local + np.array([40.0, -5.0, -20.0]))
    assert checked.telemetry().position_ned_m == pytest.approx(start + np.array([40.0, -5.0, -20.0]), abs=0.05)
    assert checked.telemetry().velocity_ned_m_s == pytest.approx([1.0, 2.0, 0.0])  # NED velocity: unchanged
    checked.set_velocity_ned(3.0, -1.0, 0.5)
    assert link.commands == [(3.0, -1.0, 0.5)]  # commands go to the vehicle as they are


def test_a_vehicle_far_away_is_refused_whatever_its_local_frame() -> None:
    origin = GeoOrigin(PAPER.home.lat_deg, PAPER.home.lon_deg, PAPER.home.alt_m)
    far_lat, far_lon, alt = origin.ned_to_geodetic(home_ned_m(PAPER, 1) + np.array([0.0, 60.0, 0.0]))
    link = FixedLink(VehicleTelemetry(position_ned_m=home_ned_m(PAPER, 1), lat_deg=far_lat, lon_deg=far_lon,
                                      alt_amsl_m=alt))
    with pytest.raises(VehicleMismatchError, match=r"GPS fix .* is 60 m from"):
        HomeCheckedLink(link, PAPER, 1, max_offset_m=15.0).wait_healthy()  # type: ignore[arg-type]


@pytest.mark.network
@pytest.mark.timeout(120)
def test_agent_refuses_a_vehicle_far_from_the_scenario_home(tmp_path: Path) -> None:
    """The server flies the paper scenario at its home; the agent is given the same scenario
    with its home moved ~1.1 km north: it refuses before arming (nothing in the tlog)."""
    policy = paper_policy(tmp_path.parent)
    text, _ = scenario_text("paper")
    moved = re.sub(r"lat_deg = ([0-9.]+)", lambda m: f"lat_deg = {float(m.group(1)) + 0.01:.6f}", text, count=1)
    assert moved != text
    (tmp_path / "elsewhere.toml").write_text(moved)
    port = free_udp_block(1, "127.0.0.1")
    server = start(swarm_cli("sitl", "--scenario", "paper", "--vehicles", "1", "--speed", "4", "--base-port",
                             str(port), "--bind-base-port", "0", "--gcs-bind-base-port", "0", "--tlog-dir",
                             str(tmp_path)), tmp_path / "sitl.out")
    try:
        agent = subprocess.run(swarm_cli("agent", "--uav", "0", "--scenario", str(tmp_path / "elsewhere.toml"),
                                         "--policy", policy, "--connect", f"udpin://127.0.0.1:{port}",
                                         "--speed", "4", "--no-multicast", "--zenoh-listen", "tcp/127.0.0.1:0"),
                               cwd=REPO, check=False, capture_output=True, text=True, timeout=90)
        server.send_signal(signal.SIGINT)
        server.wait(30)
    finally:
        if server.poll() is None:
            kill_tree(server)
    assert agent.returncode == 2, agent.stderr
    assert re.search(r"GPS fix .* is 11\d\d m from where scenario 'paper' puts UAV 0's start", agent.stderr)
    tlog = read_tlog(tmp_path / "vehicle1.tlog", 1)
    assert tlog.frames_received >= 1 and tlog.moving_commands() == 0 and tlog.setpoints_received == {}
