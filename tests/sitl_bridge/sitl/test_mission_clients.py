"""Real clients run missions on the server over loopback UDP: the MAVSDK 4.x ``Mission`` and
``MissionRaw`` plugins (upload, download, start, progress to the last item, geofence upload)
and pymavlink (the protocol by hand, MISSION_ITEM_REACHED of every item)."""

import math

import pytest
from pymavlink.dialects.v20 import common as mavlink

from tests.harness.ports import free_udp_port
from tests.harness.sitl_harness import MavClient, running_sitl
from tests.harness.waiting import wait_until

pytestmark = pytest.mark.network
SPEED = 4.0


def _offsets_deg(server, north_m: float, east_m: float) -> tuple[float, float]:
    """Latitude and longitude of vehicle 1's start moved by (north, east) metres."""
    n0, e0, _ = server.fleet.starts_ned_m[0].tolist()
    lat, lon, _ = server.fleet.origin.ned_to_geodetic_scalar(n0 + north_m, e0 + east_m, 0.0)
    return lat, lon


@pytest.fixture
def mavsdk_system():
    pytest.importorskip("mavsdk")
    from mavsdk import ComponentType, Configuration, Mavsdk

    port = free_udp_port()
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    assert sdk.add_any_connection(f"udpin://127.0.0.1:{port}").name == "SUCCESS"
    try:
        yield port, sdk
    finally:
        sdk.destroy()


def test_mavsdk_mission_plugin_uploads_downloads_and_flies_to_the_last_item(mavsdk_system):
    from mavsdk.plugins.action import Action
    from mavsdk.plugins.mission import Mission, MissionItem, MissionPlan
    from mavsdk.plugins.telemetry import Telemetry

    port, sdk = mavsdk_system
    with running_sitl([port], speed=SPEED) as server:
        system = sdk.first_autopilot(15.0)
        assert system is not None
        mission, action, tel = Mission(system), Action(system), Telemetry(system)
        wait_until(tel.health_all_ok, 10, "health_all_ok")
        points = [(0.0, 0.0), (12.0, 0.0), (12.0, 12.0)]
        items = [MissionItem(*_offsets_deg(server, n, e), relative_altitude_m=6.0, speed_m_s=3.0,
                             is_fly_through=False, acceptance_radius_m=1.0) for n, e in points]
        mission.upload_mission(MissionPlan(items))
        downloaded = mission.download_mission()
        assert len(downloaded.mission_items) == 3
        for sent, got in zip(items, downloaded.mission_items, strict=True):
            assert got.latitude_deg == pytest.approx(sent.latitude_deg, abs=1e-7)
            assert got.longitude_deg == pytest.approx(sent.longitude_deg, abs=1e-7)
            assert got.relative_altitude_m == pytest.approx(6.0, abs=0.01)
        action.arm()
        wait_until(tel.armed, 5, "armed")
        mission.start_mission()
        progress = wait_until(lambda: (p := mission.mission_progress()).current == p.total == 3 and p, 90,
                              lambda: f"the last item (progress {mission.mission_progress()})")
        assert progress.total == 3
        wait_until(mission.is_mission_finished, 10, "is_mission_finished")
        end = server.fleet.batch.pos_ned_m[0] - server.fleet.starts_ned_m[0]
        assert math.hypot(end[0] - 12.0, end[1] - 12.0) < 1.5 and -end[2] == pytest.approx(6.0, abs=0.9)
        assert server.rejects().total() == 0


def test_mavsdk_mission_raw_uploads_a_mission_and_a_geofence_and_reads_them_back(mavsdk_system):
    from mavsdk.plugins.action import Action
    from mavsdk.plugins.mission_raw import MissionItem, MissionRaw
    from mavsdk.plugins.telemetry import Telemetry

    port, sdk = mavsdk_system
    with running_sitl([port], speed=SPEED) as server:
        system = sdk.first_autopilot(15.0)
        assert system is not None
        raw, action, tel = MissionRaw(system), Action(system), Telemetry(system)
        wait_until(tel.health_all_ok, 10, "health_all_ok")

        def item(seq: int, command: int, north_m: float, east_m: float, alt_m: float, p1: float = 0.0,
                 mission_type: int = 0) -> MissionItem:
            lat, lon = _offsets_deg(server, north_m, east_m)
            return MissionItem(seq, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, command, int(seq == 0), 1, p1, 0.0,
                               0.0, math.nan, round(lat * 1e7), round(lon * 1e7), alt_m, mission_type)

        plan = [item(0, mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 5.0), item(1, mavlink.MAV_CMD_NAV_WAYPOINT, 10, 0, 5.0),
                item(2, mavlink.MAV_CMD_NAV_LAND, 10, 0, 0.0)]
        raw.upload_mission(plan)
        got = raw.download_mission()
        assert [(m.seq, m.command, m.x, m.y) for m in got] == [(m.seq, m.command, m.x, m.y) for m in plan]
        corners = [(-30, -30), (-30, 30), (30, 30), (30, -30)]
        fence = [item(k, mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, n, e, 0.0, 4.0, mission_type=1)
                 for k, (n, e) in enumerate(corners)]
        raw.upload_geofence(fence)
        assert [(m.command, m.x, m.y) for m in raw.download_geofence()] == [(m.command, m.x, m.y) for m in fence]
        assert len(server.fleet.autopilots[0].geofence.zones) == 1
        action.arm()
        wait_until(tel.armed, 5, "armed")
        raw.start_mission()
        wait_until(lambda: not tel.armed(), 90, "landed and disarmed at the mission's end")
        end = server.fleet.batch.pos_ned_m[0] - server.fleet.starts_ned_m[0]
        assert math.hypot(end[0] - 10.0, end[1]) < 1.5 and server.fleet.batch.on_ground[0]


def test_pymavlink_uploads_by_hand_and_sees_every_item_reached():
    client = MavClient()
    try:
        with running_sitl([client.port], speed=SPEED) as server:
            client.wait_type("HEARTBEAT")
            points = [(0.0, 0.0, mavlink.MAV_CMD_NAV_TAKEOFF), (8.0, 0.0, mavlink.MAV_CMD_NAV_WAYPOINT),
                      (8.0, 8.0, mavlink.MAV_CMD_NAV_WAYPOINT), (8.0, 8.0, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH)]
            mav = client.conn.mav
            mav.mission_count_send(1, 1, len(points), 0)
            for _ in points:
                request = client.wait_type("MISSION_REQUEST_INT")
                n, e, command = points[request.seq]
                lat, lon = _offsets_deg(server, n, e)
                frame = (mavlink.MAV_FRAME_MISSION if command == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH
                         else mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
                mav.mission_item_int_send(1, 1, request.seq, frame, command, 0, 1, 0, 0, 0, math.nan,
                                          round(lat * 1e7), round(lon * 1e7), 5.0, 0)
            assert client.wait_type("MISSION_ACK").type == mavlink.MAV_MISSION_ACCEPTED
            client.wait_type("HEARTBEAT", lambda m: m.system_status == mavlink.MAV_STATE_STANDBY, 10)
            assert client.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_ACCEPTED
            assert client.command(mavlink.MAV_CMD_MISSION_START, 0, 3) == mavlink.MAV_RESULT_ACCEPTED
            reached: list[int] = []
            client.wait(lambda m: m.get_type() == "MISSION_ITEM_REACHED" and reached.append(m.seq) is None
                        and m.seq == 3, 60)
            assert reached == [0, 1, 2, 3]
            rtl = (4 << 16) | (5 << 24)
            client.wait_type("HEARTBEAT", lambda m: m.custom_mode == rtl, 5)
    finally:
        client.close()


def test_mavsdk_mission_raw_flies_an_arducopter_mission_to_its_last_item(mavsdk_system):
    """ArduCopter's numbering: item 0 is home, the takeoff comes first (``ModeAuto::init``);
    MAVSDK's MissionRaw uploads and reads back the items as they are and starts AUTO."""
    from mavsdk.plugins.action import Action
    from mavsdk.plugins.mission_raw import MissionItem, MissionRaw
    from mavsdk.plugins.telemetry import Telemetry

    port, sdk = mavsdk_system
    with running_sitl([port], speed=SPEED, autopilot="ardupilot", ready_after_s=0.0) as server:
        system = sdk.first_autopilot(15.0)
        assert system is not None
        raw, action, tel = MissionRaw(system), Action(system), Telemetry(system)

        def item(seq: int, command: int, north_m: float, east_m: float, alt_m: float) -> MissionItem:
            lat, lon = _offsets_deg(server, north_m, east_m)
            return MissionItem(seq, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, command, int(seq == 0), 1, 0.0, 0.0,
                               0.0, math.nan, round(lat * 1e7), round(lon * 1e7), alt_m, 0)

        plan = [item(0, mavlink.MAV_CMD_NAV_WAYPOINT, 0, 0, 0.0), item(1, mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 5.0),
                item(2, mavlink.MAV_CMD_NAV_WAYPOINT, 10, 0, 5.0), item(3, mavlink.MAV_CMD_NAV_LAND, 10, 0, 0.0)]
        raw.upload_mission(plan)
        assert [(m.seq, m.command, m.x, m.y) for m in raw.download_mission()] == \
            [(m.seq, m.command, m.x, m.y) for m in plan]
        action.arm()
        wait_until(tel.armed, 5, "armed")
        raw.start_mission()
        wait_until(lambda: (p := raw.mission_progress()).current == p.total == 4, 90,
                   lambda: f"the last item (progress {raw.mission_progress()})")
        wait_until(lambda: not tel.armed(), 60, "landed and disarmed at the mission's end")
        end = server.fleet.batch.pos_ned_m[0] - server.fleet.starts_ned_m[0]
        assert math.hypot(end[0] - 10.0, end[1]) < 1.5 and server.fleet.batch.on_ground[0]


def test_mavsdk_mission_plugin_against_arducopter_needs_a_takeoff_first_and_then_flies(mavsdk_system):
    """MAVSDK's Mission plugin sends waypoints (and their speed changes) only, no takeoff item:
    on the ground AUTO is refused ("Auto: Missing Takeoff Cmd", ``ModeAuto::init``); taken off
    first (GUIDED), the same mission flies to its last item."""
    from mavsdk.plugins.action import Action
    from mavsdk.plugins.mission import Mission, MissionError, MissionItem, MissionPlan
    from mavsdk.plugins.telemetry import Telemetry

    port, sdk = mavsdk_system
    with running_sitl([port], speed=SPEED, autopilot="ardupilot", ready_after_s=0.0) as server:
        system = sdk.first_autopilot(15.0)
        assert system is not None
        mission, action, tel = Mission(system), Action(system), Telemetry(system)
        points = [(0.0, 0.0), (12.0, 0.0), (12.0, 12.0)]
        items = [MissionItem(*_offsets_deg(server, n, e), relative_altitude_m=6.0, speed_m_s=3.0,
                             is_fly_through=False, acceptance_radius_m=1.0) for n, e in points]
        mission.upload_mission(MissionPlan(items))
        downloaded = mission.download_mission()
        assert [(round(m.latitude_deg, 6), round(m.longitude_deg, 6)) for m in downloaded.mission_items] == \
            [(round(m.latitude_deg, 6), round(m.longitude_deg, 6)) for m in items]
        action.arm()
        wait_until(tel.armed, 5, "armed")
        with pytest.raises(MissionError):
            mission.start_mission()
        assert "Auto: Missing Takeoff Cmd" in server.fleet.autopilots[0].state.texts
        action.set_takeoff_altitude(6.0)
        action.takeoff()
        # MAVSDK asks ArduCopter for no position stream: the height is read from the server
        height_m = lambda: float(server.fleet.starts_ned_m[0][2] - server.fleet.batch.pos_ned_m[0][2])  # noqa: E731
        wait_until(lambda: height_m() > 5.0, 60, lambda: f"airborne (height {height_m():.1f} m, "
                   f"{server.fleet.autopilots[0].state.texts[-3:]})")
        mission.start_mission()
        wait_until(lambda: (p := mission.mission_progress()).current == p.total == 3, 90,
                   lambda: f"the last item (progress {mission.mission_progress()})")
        end = server.fleet.batch.pos_ned_m[0] - server.fleet.starts_ned_m[0]
        assert math.hypot(end[0] - 12.0, end[1] - 12.0) < 1.5
