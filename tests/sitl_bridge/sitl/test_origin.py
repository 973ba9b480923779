"""Each vehicle's local NED origin, over loopback UDP with pymavlink: per vehicle (its own
start, as a real PX4) or the scenario's; GPS_GLOBAL_ORIGIN and HOME_POSITION report it,
SET_GPS_GLOBAL_ORIGIN moves it on the ground only, and local setpoints fly in that frame."""

import math

import pytest
from pymavlink.dialects.v20 import common as mavlink

from tests.harness.sitl_harness import MavClient, running_sitl

pytestmark = pytest.mark.network
POSITION_MASK = 0b0000_1111_1111_1000  # position used, velocity/acceleration/yaw ignored


@pytest.fixture
def clients():
    made = [MavClient(), MavClient()]
    try:
        yield made
    finally:
        for c in made:
            c.close()


def _origin_deg(msg) -> tuple[float, float]:
    return msg.latitude * 1e-7, msg.longitude * 1e-7


@pytest.mark.parametrize("origin", ["per-vehicle", "scenario"])
def test_local_frames_are_the_vehicles_own_or_the_scenarios(clients, origin):
    with running_sitl([c.port for c in clients], speed=2.0, origin=origin) as server:
        for i, client in enumerate(clients):
            start = server.fleet.starts_ned_m[i].tolist()
            local = client.wait_type("LOCAL_POSITION_NED")
            expected = (0.0, 0.0) if origin == "per-vehicle" else (start[0], start[1])
            assert (local.x, local.y) == pytest.approx(expected, abs=0.01)
            home = client.wait_type("HOME_POSITION", timeout_s=5.0)
            assert (home.x, home.y) == pytest.approx(expected, abs=0.01)
            client.wait_type("HEARTBEAT", lambda m: m.system_status == mavlink.MAV_STATE_STANDBY)
            request = mavlink.MAV_CMD_REQUEST_MESSAGE
            assert client.command(request, mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN, target=i + 1) == 0
            gpo = client.wait_type("GPS_GLOBAL_ORIGIN")
            o = (0.0, 0.0) if origin == "scenario" else (start[0], start[1])
            lat, lon, _ = server.fleet.origin.ned_to_geodetic_scalar(o[0], o[1], 0.0)
            assert _origin_deg(gpo) == pytest.approx((lat, lon), abs=2e-7)
            assert gpo.altitude == round(server.fleet.origin.alt_m * 1000)
            glob = client.wait_type("GLOBAL_POSITION_INT")  # the global position is the same either way
            lat_s, lon_s, _ = server.fleet.origin.ned_to_geodetic_scalar(start[0], start[1], 0.0)
            assert (glob.lat * 1e-7, glob.lon * 1e-7) == pytest.approx((lat_s, lon_s), abs=2e-7)


def test_set_gps_global_origin_moves_the_frame_on_the_ground_only(clients):
    client = clients[0]
    with running_sitl([clients[0].port, clients[1].port], speed=2.0, origin="per-vehicle") as server:
        home = server.fleet.origin
        start = server.fleet.starts_ned_m[0].tolist()
        client.wait_type("HEARTBEAT", lambda m: m.system_status == mavlink.MAV_STATE_STANDBY)
        client.conn.mav.set_gps_global_origin_send(1, round(home.lat_deg * 1e7), round(home.lon_deg * 1e7),
                                                   round(home.alt_m * 1000))
        gpo = client.wait_type("GPS_GLOBAL_ORIGIN", lambda m: abs(m.latitude * 1e-7 - home.lat_deg) < 1e-6)
        assert _origin_deg(gpo) == pytest.approx((home.lat_deg, home.lon_deg), abs=2e-7)
        local = client.wait_type("LOCAL_POSITION_NED", lambda m: abs(m.x - start[0]) < 0.05)
        assert local.y == pytest.approx(start[1], abs=0.05)

        # fly to 4 m north of the start, 5 m up, by a position setpoint in the (moved) local frame
        target = (start[0] + 4.0, start[1], -5.0)
        assert client.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_ACCEPTED
        assert client.command(mavlink.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 6), home.alt_m + 5.0) == 0

        def setpoint() -> None:
            client.conn.mav.set_position_target_local_ned_send(0, 1, 1, mavlink.MAV_FRAME_LOCAL_NED, POSITION_MASK,
                                                               *target, 0, 0, 0, 0, 0, 0, 0, 0)

        client.wait_type("EXTENDED_SYS_STATE", lambda m: m.landed_state == mavlink.MAV_LANDED_STATE_IN_AIR, 20)
        setpoint()
        assert client.command(mavlink.MAV_CMD_DO_SET_MODE, 1, 6, 0) == mavlink.MAV_RESULT_ACCEPTED
        client.wait_type("LOCAL_POSITION_NED", lambda m: math.dist((m.x, m.y, m.z), target) < 0.3, 20, every=setpoint)
        world = server.fleet.batch.pos_ned_m[0].tolist()
        assert math.dist(world, target) < 0.4  # the frame is the world's now

        rejected = server.rejects()["origin_in_air"]
        client.conn.mav.set_gps_global_origin_send(1, round((home.lat_deg + 1e-3) * 1e7), round(home.lon_deg * 1e7),
                                                   round(home.alt_m * 1000))
        gpo = client.wait_type("GPS_GLOBAL_ORIGIN", timeout_s=5.0)
        assert _origin_deg(gpo) == pytest.approx((home.lat_deg, home.lon_deg), abs=2e-7)  # unchanged
        assert server.rejects()["origin_in_air"] == rejected + 1
