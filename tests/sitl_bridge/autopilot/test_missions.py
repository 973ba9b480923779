"""Missions, fences and takeoff altitudes against the autopilot logic without sockets: the
mission protocol's answers (PX4's ``mavlink_mission.cpp``), AUTO.MISSION flying the items,
uploaded geofences with GF_ACTION, and NAV_TAKEOFF's altitude rules (PX4's ``takeoff.cpp``)."""

import math

import pytest
from pymavlink.dialects.v20 import common as mavlink

from tests.harness.sitl_harness import PX4_HOLD, PX4_TAKEOFF, FleetHarness, mission_item, ned_to_lat_lon, upload

OK = mavlink.MAV_RESULT_ACCEPTED
ARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM
WP, TAKEOFF, LAND, RTL = (mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_CMD_NAV_TAKEOFF, mavlink.MAV_CMD_NAV_LAND,
                          mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH)
PX4_MISSION = (4 << 16) | (4 << 24)
HOME_ALT_M = 488.0  # the paper scenario's home


def drain(h: FleetHarness, i: int = 0) -> list:
    out = list(h.handlers[i].outbox)
    h.handlers[i].outbox.clear()
    return out


def square_mission(h: FleetHarness, alt_m: float = 8.0) -> list:
    """Takeoff, two waypoints 10 m apart, land: around vehicle 0's start."""
    n0, e0, _ = h.pos()
    a = ned_to_lat_lon(h.fleet, n0 + 10.0, e0)
    b = ned_to_lat_lon(h.fleet, n0 + 10.0, e0 + 10.0)
    here = ned_to_lat_lon(h.fleet, n0, e0)
    return [mission_item(0, TAKEOFF, *here, alt_m), mission_item(1, WP, *a, alt_m, 0.0, 1.0),
            mission_item(2, WP, *b, alt_m, 1.0, 1.0), mission_item(3, LAND, *b, 0.0)]


def test_upload_then_download_returns_the_same_items():
    h = FleetHarness()
    items = square_mission(h)
    assert upload(h, items).type == mavlink.MAV_MISSION_ACCEPTED
    replies = h.send(mavlink.MAVLink_mission_request_list_message(1, 1, 0))
    (count,) = [m for m in replies if m.get_type() == "MISSION_COUNT"]
    assert count.count == 4
    got = []
    for seq in range(4):
        (item,) = [m for m in h.send(mavlink.MAVLink_mission_request_int_message(1, 1, seq, 0))
                   if m.get_type() == "MISSION_ITEM_INT"]
        got.append((item.seq, item.command, item.x, item.y, item.z, item.frame))
    assert got == [(m.seq, m.command, m.x, m.y, m.z, m.frame) for m in items]
    h.send(mavlink.MAVLink_mission_ack_message(1, 1, mavlink.MAV_MISSION_ACCEPTED, 0))
    assert h.handlers[0].missions.state == "idle"


def test_the_mission_flies_every_item_in_order_and_lands():
    h = FleetHarness()
    items = square_mission(h)
    start = h.pos()
    assert upload(h, items).type == mavlink.MAV_MISSION_ACCEPTED
    h.run(1.1)
    drain(h)
    assert h.set_mode(4, 4) == OK and h.custom_mode() == PX4_MISSION
    assert h.command(ARM, 1) == OK
    reached, currents = [], []

    def collect() -> None:
        for m in drain(h):
            if m.get_type() == "MISSION_ITEM_REACHED":
                reached.append(m.seq)
            elif m.get_type() == "MISSION_CURRENT":
                currents.append(m.seq)

    h.run_until(lambda: 2 in reached, 60.0, every=collect)
    assert -h.pos()[2] == pytest.approx(8.0, abs=0.9)
    assert math.hypot(h.pos()[0] - start[0] - 10.0, h.pos()[1] - start[1] - 10.0) < 1.5
    h.run_until(lambda: not h.ap().state.armed, 60.0, every=collect)
    collect()
    assert reached == [0, 1, 2, 3]
    assert sorted(set(currents)) == [0, 1, 2, 3]
    assert h.fleet.batch.on_ground[0]


def test_mission_mode_needs_a_mission_and_mission_start_and_set_current_check_the_index():
    h = FleetHarness()
    h.run(1.1)
    assert h.set_mode(4, 4) == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    assert h.command(mavlink.MAV_CMD_MISSION_START, 0, 0) == mavlink.MAV_RESULT_DENIED
    assert upload(h, square_mission(h)).type == mavlink.MAV_MISSION_ACCEPTED
    assert h.command(mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, 7) == mavlink.MAV_RESULT_DENIED
    assert h.command(mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, 2) == OK
    assert h.ap().mission_run.current == 2
    assert h.command(mavlink.MAV_CMD_MISSION_START, 1, 3) == OK
    assert h.custom_mode() == PX4_MISSION and h.ap().mission_run.current == 1
    h.send(mavlink.MAVLink_mission_set_current_message(1, 1, 9))
    assert "WPM: WP CURR CMD: Not in list" in h.ap().state.texts
    assert h.handlers[0].rejects["mission_seq_out_of_range"] == 2


def test_bad_uploads_get_px4s_answers_and_are_counted():
    h = FleetHarness()
    rejects = h.handlers[0].rejects
    (ack,) = h.send(mavlink.MAVLink_mission_count_message(1, 1, 501, 0))
    assert ack.type == mavlink.MAV_MISSION_NO_SPACE
    cases = [
        (mission_item(0, WP, 95.0, 8.5, 10.0), mavlink.MAV_MISSION_INVALID_PARAM5_X),
        (mission_item(0, WP, 47.4, 190.0, 10.0), mavlink.MAV_MISSION_INVALID_PARAM6_Y),
        (mission_item(0, WP, 47.4, 8.5, 10.0, frame=mavlink.MAV_FRAME_LOCAL_NED),
         mavlink.MAV_MISSION_UNSUPPORTED_FRAME),
        (mission_item(0, mavlink.MAV_CMD_DO_FLIGHTTERMINATION, frame=mavlink.MAV_FRAME_MISSION),
         mavlink.MAV_MISSION_UNSUPPORTED),
        (mission_item(0, mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, 47.4, 8.5, 0.0, 50.0), mavlink.MAV_MISSION_ERROR),
    ]
    for item, code in cases:
        assert upload(h, [item]).type == code, code
    polygon = [mission_item(k, mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, 47.4, 8.5 + k * 1e-4, 0.0, 2.0,
                            mission_type=1) for k in range(2)]
    assert upload(h, polygon, mission_type=1).type == mavlink.MAV_MISSION_ERROR
    assert rejects["mission_no_space"] == 1 and rejects["mission_invalid_param5_x"] == 1
    assert rejects["mission_error"] == 2 and rejects["mission_unsupported_frame"] == 1
    (ack,) = h.send(mavlink.MAVLink_mission_count_message(1, 1, 1, 7))
    assert ack.type == mavlink.MAV_MISSION_UNSUPPORTED
    assert h.ap().mission_run is None and not h.ap().geofence


def test_a_sequence_gap_is_ignored_and_the_item_asked_for_again():
    h = FleetHarness()
    items = square_mission(h)
    h.send(mavlink.MAVLink_mission_count_message(1, 1, 4, 0))
    assert h.send(items[0])[0].seq == 1  # the next request
    assert [m.get_type() for m in h.send(items[2])] == []  # seq 2 while 1 is expected: ignored
    assert h.handlers[0].rejects["mission_unexpected_seq"] == 1
    h.run(0.6)
    again = [m for m in drain(h) if m.get_type() == "MISSION_REQUEST_INT"]
    assert again and again[0].seq == 1
    for item in items[1:]:
        replies = h.send(item)
    assert replies[-1].get_type() == "MISSION_ACK" and replies[-1].type == mavlink.MAV_MISSION_ACCEPTED


def test_a_stalled_upload_times_out_and_a_download_out_of_order_ends():
    h = FleetHarness()
    h.send(mavlink.MAVLink_mission_count_message(1, 1, 3, 0))
    h.run(5.5)
    assert "Operation timeout" in h.ap().state.texts and h.handlers[0].missions.state == "idle"
    assert upload(h, square_mission(h)).type == mavlink.MAV_MISSION_ACCEPTED
    h.send(mavlink.MAVLink_mission_request_list_message(1, 1, 0))
    replies = h.send(mavlink.MAVLink_mission_request_int_message(1, 1, 3, 0))
    acks = [m for m in replies if m.get_type() == "MISSION_ACK"]
    assert acks and acks[0].type == mavlink.MAV_MISSION_ERROR
    assert "WPM: REJ. CMD: Req. WP was unexpected" in h.ap().state.texts


def test_clear_all_empties_every_list():
    h = FleetHarness()
    assert upload(h, square_mission(h)).type == mavlink.MAV_MISSION_ACCEPTED
    (ack,) = [m for m in h.send(mavlink.MAVLink_mission_clear_all_message(1, 1, mavlink.MAV_MISSION_TYPE_ALL))
              if m.get_type() == "MISSION_ACK"]
    assert ack.type == mavlink.MAV_MISSION_ACCEPTED
    assert h.ap().mission_run is None
    assert all(not items for items in h.handlers[0].mission_lists.items.values())


def _fence_square(h: FleetHarness, half_m: float, command: int) -> list:
    n0, e0, _ = h.pos()
    corners = [(n0 - half_m, e0 - half_m), (n0 - half_m, e0 + half_m), (n0 + half_m, e0 + half_m),
               (n0 + half_m, e0 - half_m)]
    return [mission_item(k, command, *ned_to_lat_lon(h.fleet, n, e), 0.0, 4.0, mission_type=1)
            for k, (n, e) in enumerate(corners)]


def test_an_uploaded_inclusion_polygon_holds_a_vehicle_that_leaves_it():
    h = FleetHarness()
    fence = _fence_square(h, 8.0, mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION)
    assert upload(h, fence, mission_type=1).type == mavlink.MAV_MISSION_ACCEPTED
    h.airborne_at(5.0)
    start = h.pos()
    h.velocity(3.0, 0.0, 0.0)
    assert h.set_mode(6) == OK
    h.run_until(lambda: h.custom_mode() == PX4_HOLD, 10.0, every=lambda: h.velocity(3.0, 0.0, 0.0))
    assert any("outside the inclusion zones" in t for t in h.ap().state.texts)
    h.run(4.0)
    assert h.pos()[0] - start[0] < 8.0 + 4.0  # stopped near the edge, not flown on
    assert h.speed() < 0.2


def test_an_exclusion_circle_triggers_gf_action_rtl():
    h = FleetHarness()
    h.ap().params.set("GF_ACTION", 3)
    n0, e0, _ = h.pos()
    circle = [mission_item(0, mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, *ned_to_lat_lon(h.fleet, n0 + 12.0, e0),
                           0.0, 5.0, mission_type=1)]
    assert upload(h, circle, mission_type=1).type == mavlink.MAV_MISSION_ACCEPTED
    h.airborne_at(5.0)
    h.velocity(3.0, 0.0, 0.0)
    assert h.set_mode(6) == OK
    h.run_until(lambda: h.custom_mode() == (4 << 16) | (5 << 24), 10.0, every=lambda: h.velocity(3.0, 0.0, 0.0))
    assert any("inside an exclusion zone" in t for t in h.ap().state.texts)


@pytest.mark.parametrize(("alt_amsl_m", "height_m", "text"), [
    (10.0, 2.5, "Using minimum takeoff altitude: 2.50 m"),  # MAVProxy's `takeoff 10`: AMSL, below home
    (math.nan, 2.5, "Using minimum takeoff altitude: 2.50 m"),
    (HOME_ALT_M + 7.0, 7.0, None),
])
def test_takeoff_altitude_is_amsl_with_px4s_minimum(alt_amsl_m: float, height_m: float, text: str | None):
    h = FleetHarness()
    h.run(1.1)
    assert h.command(ARM, 1) == OK
    assert h.command(TAKEOFF, math.nan, 0, 0, math.nan, math.nan, math.nan, alt_amsl_m) == OK
    assert h.custom_mode() == PX4_TAKEOFF
    h.run(0.5)
    assert not h.fleet.batch.on_ground[0]  # never sits on the pad in Takeoff
    h.run_until(lambda: h.custom_mode() == PX4_HOLD, 30.0)
    h.run(3.0)
    assert -h.pos()[2] == pytest.approx(height_m, abs=0.15)
    assert h.ap().state.armed  # no pre-flight auto-disarm
    if text is not None:
        assert text in h.ap().state.texts
    else:
        assert not any("minimum takeoff" in t for t in h.ap().state.texts)


def test_takeoff_below_the_current_altitude_stays_there():
    h = FleetHarness()
    h.airborne_at(6.0)
    h.ap().params.set("MIS_TAKEOFF_ALT", 2.5)
    assert h.command(TAKEOFF, math.nan, 0, 0, math.nan, math.nan, math.nan, HOME_ALT_M + 3.0) == OK
    assert "Already higher than takeoff altitude" in h.ap().state.texts
    h.run_until(lambda: h.custom_mode() == PX4_HOLD, 10.0)
    assert -h.pos()[2] == pytest.approx(6.0, abs=0.3)


def test_unknown_mode_numbers_are_answered_as_px4_commander_does_and_counted():
    """Commander::handle_command: a main mode it does not know selects no navigation state and
    is ACCEPTED without a change; an AUTO sub mode it does not know is TEMPORARILY_REJECTED with
    "Unsupported auto mode"; a mode PX4 has that the simulator does not fly is UNSUPPORTED."""
    h = FleetHarness()
    h.run(1.1)
    assert h.set_mode(99, 0) == mavlink.MAV_RESULT_ACCEPTED
    assert h.set_mode(4, 42) == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    assert "Unsupported auto mode" in h.ap().state.texts
    assert h.set_mode(2, 0) == mavlink.MAV_RESULT_UNSUPPORTED  # ALTCTL: PX4's, not flown here
    assert h.handlers[0].rejects["unknown_mode"] == 3
    assert h.custom_mode() == PX4_HOLD
