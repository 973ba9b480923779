"""Protocol pieces of the simulated autopilot: frame splitting and reject counting, PX4
modes, parameters (bytewise integers), setpoint type_mask/frames, stream scheduling,
REQUEST_MESSAGE / SET_MESSAGE_INTERVAL, missions, time sync."""

import math
import re
import struct

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sitl_bridge.autopilot import telemetry as tm
from sitl_bridge.autopilot.mode_wire import custom_mode_of, mode_from_custom_mode, mode_from_set_mode
from sitl_bridge.autopilot.modes import FlightMode
from sitl_bridge.autopilot.params import INT32, REAL32, ParamTable, default_specs, int_to_wire, wire_to_int
from sitl_bridge.autopilot.setpoints import SetpointRejectedError, parse_local_ned
from sitl_bridge.autopilot.telemetry import StreamSchedule
from sitl_bridge.mavlink.dialects import ARDUPILOT, PX4
from sitl_bridge.mavlink.framing import FrameDecoder
from tests.harness.sitl_harness import FleetHarness

CLIENT = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)


def frame(msg: mavlink.MAVLink_message) -> bytes:
    return msg.pack(CLIENT)


HB = frame(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))


def test_px4_custom_modes():
    assert custom_mode_of(FlightMode.HOLD, PX4) == 50593792
    assert custom_mode_of(FlightMode.OFFBOARD, PX4) == 393216
    assert custom_mode_of(FlightMode.TAKEOFF, PX4) == 33816576
    assert custom_mode_of(FlightMode.RTL, PX4) == 84148224
    assert custom_mode_of(FlightMode.LAND, PX4) == 100925440
    assert mode_from_set_mode(4, 3, PX4) == FlightMode.HOLD
    assert mode_from_set_mode(6, 0, PX4) == FlightMode.OFFBOARD
    assert mode_from_set_mode(math.nan, 0, PX4) is None
    assert mode_from_set_mode(4.5, 3, PX4) is None
    assert mode_from_custom_mode(100925440, PX4) == FlightMode.LAND


PX4_FLOWN = [mode for mode in FlightMode if mode not in (FlightMode.MANUAL, FlightMode.BRAKE)]


def test_only_the_arducopter_modes_have_no_px4_wire_mode():
    for mode in (FlightMode.MANUAL, FlightMode.BRAKE):
        with pytest.raises(ValueError):
            custom_mode_of(mode, PX4)


@pytest.mark.parametrize("mode", PX4_FLOWN)
def test_every_flight_mode_round_trips_through_the_px4_wire(mode: FlightMode):
    custom_mode = custom_mode_of(mode, PX4)
    assert mode_from_custom_mode(custom_mode, PX4) is mode
    _, main, sub = PX4.set_mode_params(PX4.decode_mode(custom_mode), armed=False)
    assert mode_from_set_mode(main, sub, PX4) is mode


def test_px4_modes_the_firmware_does_not_fly_decode_to_none():
    assert mode_from_set_mode(1, 0, PX4) is None  # MANUAL: in PX4's table, not flown here
    assert mode_from_set_mode(4, 1, PX4) is None  # AUTO.READY
    assert mode_from_set_mode(4, 0, PX4) is None  # AUTO without a sub mode
    assert mode_from_set_mode(256, 0, PX4) is None and mode_from_set_mode(-6, 0, PX4) is None
    assert mode_from_custom_mode(99 << 16, PX4) is None
    # PX4 reads the sub mode under AUTO only, and never the reserved low 16 bits
    assert mode_from_set_mode(6, 5, PX4) is FlightMode.OFFBOARD
    assert mode_from_custom_mode((6 << 16) | (5 << 24) | 0x1234, PX4) is FlightMode.OFFBOARD


def test_decoder_splits_datagrams_and_counts_each_kind():
    d = FrameDecoder()
    good = HB + frame(mavlink.MAVLink_ping_message(1, 2, 0, 0))
    assert [m.get_type() for m in d.decode(good)] == ["HEARTBEAT", "PING"]
    bad_crc = bytearray(HB)
    bad_crc[-1] ^= 0xFF
    assert d.decode(bytes(bad_crc)) == []
    assert d.rejects["bad_crc"] == 1
    assert d.decode(HB[:-3]) == []
    assert d.rejects["truncated"] >= 1
    assert [m.get_type() for m in d.decode(b"\x01\x02garbage" + HB)] == ["HEARTBEAT"]
    assert d.rejects["garbage_bytes"] == 9
    unknown = bytearray(HB)
    unknown[7:10] = (0xF0, 0xFF, 0x00)  # msgid 65520: not in the dialect
    assert d.decode(bytes(unknown)) == []
    assert d.rejects["unknown_msgid"] == 1


def test_a_lying_length_does_not_swallow_the_next_frame():
    d = FrameDecoder()
    liar = bytearray(HB)
    liar[1] = 200  # claims 200 payload bytes: runs past the datagram
    got = d.decode(bytes(liar) + HB)
    assert [m.get_type() for m in got] == ["HEARTBEAT"]
    assert d.rejects["truncated"] >= 1


def test_overlong_payload_is_a_bad_length():
    d = FrameDecoder()
    payload = bytes(20)  # HEARTBEAT's payload is 9 bytes
    header = struct.pack("<BBBBBBBHB", 0xFD, len(payload), 0, 0, 0, 255, 190, 0, 0)
    from pymavlink.generator.mavcrc import x25crc
    crc = x25crc(header[1:] + payload)
    crc.accumulate(struct.pack("B", mavlink.MAVLink_heartbeat_message.crc_extra))
    d.decode(header + payload + struct.pack("<H", crc.crc))
    assert d.rejects["bad_length"] == 1


def test_mavlink1_frames_are_accepted():
    v1 = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    v1.WIRE_PROTOCOL_VERSION = "1.0"
    raw = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(v1, force_mavlink1=True)
    assert raw[0] == 0xFE
    assert [m.get_type() for m in FrameDecoder().decode(raw)] == ["HEARTBEAT"]


def test_params_bytewise_integers_and_refusals():
    table = ParamTable(default_specs(3, 30.0))
    assert wire_to_int(int_to_wire(123456)) == 123456
    i = table.index_of("GF_ACTION")
    msg = table.value_message(i)
    assert msg.param_type == INT32 and wire_to_int(msg.param_value) == 2
    assert table["MAV_SYS_ID"] == 3
    assert table.apply_param_set("GF_ACTION", int_to_wire(3), INT32) == i
    assert table["GF_ACTION"] == 3
    assert table.apply_param_set("GF_ACTION", 5.0, REAL32) == i  # plain-float integers accepted
    assert table["GF_ACTION"] == 5
    for bad in (math.nan, math.inf, -3.0, 1e9):
        table.apply_param_set("MIS_TAKEOFF_ALT", bad, REAL32)
    assert table["MIS_TAKEOFF_ALT"] == 2.5
    assert table.refused == 4
    assert table.apply_param_set("MAV_SYS_ID", int_to_wire(9), INT32) is not None
    assert table["MAV_SYS_ID"] == 3  # read-only
    assert table.apply_param_set("NO_SUCH_PARAM", 1.0, REAL32) is None


def setpoint_msg(frame_id: int, mask: int, **fields: float) -> mavlink.MAVLink_message:
    f = {"x": 0.0, "y": 0.0, "z": 0.0, "vx": 0.0, "vy": 0.0, "vz": 0.0, "yaw": 0.0, "yaw_rate": 0.0, **fields}
    return mavlink.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, frame_id, mask, f["x"], f["y"], f["z"], f["vx"], f["vy"], f["vz"], 0, 0, 0, f["yaw"], f["yaw_rate"])


def test_setpoint_type_masks_of_mavsdk():
    vel = parse_local_ned(setpoint_msg(1, 2503, vx=1.0, vy=2.0, vz=-0.5, yaw=0.3), (0, 0, -5), 0.0)
    assert vel.vel_ned_m_s == (1.0, 2.0, -0.5) and vel.yaw_rad == 0.3
    assert all(math.isnan(p) for p in vel.pos_ned_m) and math.isnan(vel.yaw_rate_rad_s)
    pos = parse_local_ned(setpoint_msg(1, 2552, x=5.0, y=6.0, z=-7.0, vx=math.nan), (0, 0, -5), 0.0)
    assert pos.pos_ned_m == (5.0, 6.0, -7.0)
    assert all(math.isnan(v) for v in pos.vel_ned_m_s)  # ignored fields may be NaN
    body = parse_local_ned(setpoint_msg(8, 1479, vx=2.0, yaw_rate=0.5), (0, 0, -5), math.pi / 2)
    assert body.vel_ned_m_s[0] == pytest.approx(0.0, abs=1e-12)
    assert body.vel_ned_m_s[1] == pytest.approx(2.0)  # forward while facing east
    assert body.yaw_rate_rad_s == 0.5


@pytest.mark.parametrize("field,value", [("vx", math.nan), ("vy", math.inf), ("vz", 500.0), ("yaw", math.nan)])
def test_setpoint_bad_values_rejected(field, value):
    with pytest.raises(SetpointRejectedError, match=field):
        parse_local_ned(setpoint_msg(1, 2503, **{field: value}), (0, 0, 0), 0.0)


def test_setpoint_unsupported_frame_rejected():
    with pytest.raises(SetpointRejectedError, match="coordinate_frame"):
        parse_local_ned(setpoint_msg(mavlink.MAV_FRAME_GLOBAL, 2503), (0, 0, 0), 0.0)


def test_stream_schedule_default_rates_and_interval_changes():
    s = StreamSchedule()
    counts: dict[int, int] = {}
    t = 0.0
    for _ in range(1000):  # 10 s at 100 Hz
        for msgid in s.due(t):
            counts[msgid] = counts.get(msgid, 0) + 1
        t += 0.01
    assert counts[tm.GLOBAL_POSITION_INT] == 500
    assert counts[tm.ATTITUDE] == 500
    assert counts[tm.HEARTBEAT] == 10
    assert counts[tm.EXTENDED_SYS_STATE] == 50
    assert tm.VFR_HUD not in counts
    assert s.set_interval_us(tm.GLOBAL_POSITION_INT, 100_000, t)
    assert s.interval_us(tm.GLOBAL_POSITION_INT) == 100_000
    assert s.set_interval_us(tm.ATTITUDE, -1, t)
    assert s.interval_us(tm.ATTITUDE) == -1
    assert not s.set_interval_us(tm.ATTITUDE, math.nan, t)
    n = 0
    for _ in range(100):
        n += s.due(t).count(tm.GLOBAL_POSITION_INT)
        t += 0.01
    assert n == 10


def test_request_message_and_set_message_interval_over_the_handler():
    h = FleetHarness()
    h.run(1.1)
    replies = h.send(mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                                                          148, 0, 0, 0, 0, 0, 0))
    assert replies[0].get_type() == "COMMAND_ACK" and replies[0].result == mavlink.MAV_RESULT_ACCEPTED
    assert h.handlers[0].deferred_requests == [148]
    assert h.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 245, 50_000) == mavlink.MAV_RESULT_ACCEPTED
    assert h.handlers[0].schedule.interval_us(245) == 50_000
    assert h.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 9999, 50_000) == mavlink.MAV_RESULT_UNSUPPORTED


def test_empty_mission_fence_and_rally_lists():
    h = FleetHarness()
    for mission_type in (0, 1, 2):
        replies = h.send(mavlink.MAVLink_mission_request_list_message(1, 1, mission_type))
        assert [(m.get_type(), m.count, m.mission_type) for m in replies] == [("MISSION_COUNT", 0, mission_type)]
        h.send(mavlink.MAVLink_mission_ack_message(1, 1, mavlink.MAV_MISSION_ACCEPTED, mission_type))
    # an upload now starts (missions are supported): the vehicle asks for item 0
    (request,) = h.send(mavlink.MAVLink_mission_count_message(1, 1, 3, 0))
    assert (request.get_type(), request.seq, request.mission_type) == ("MISSION_REQUEST_INT", 0, 0)
    h.send(mavlink.MAVLink_mission_ack_message(1, 1, mavlink.MAV_MISSION_OPERATION_CANCELLED, 0))
    acks = h.send(mavlink.MAVLink_mission_clear_all_message(1, 1, 0))
    assert acks[0].type == mavlink.MAV_MISSION_ACCEPTED


def test_timesync_and_ping_answers():
    h = FleetHarness()
    h.run(0.5)
    (ts,) = h.send(mavlink.MAVLink_timesync_message(0, 12345))
    assert ts.ts1 == 12345 and ts.tc1 == pytest.approx(0.5e9, rel=0.05)
    (pong,) = h.send(mavlink.MAVLink_ping_message(777, 5, 0, 0))
    assert (pong.time_usec, pong.seq, pong.target_system) == (777, 5, 255)


def test_sys_status_health_bits_follow_readiness():
    from sitl_bridge.autopilot.encoders import TelemetrySnapshot

    h = FleetHarness(ready_after_s=1.0)
    snap = TelemetrySnapshot(h.fleet.batch, h.fleet.origin)
    builder = h.handlers[0].builder
    prearm = mavlink.MAV_SYS_STATUS_PREARM_CHECK
    gps = mavlink.MAV_SYS_STATUS_SENSOR_GPS
    boot = builder.sys_status(snap, 0.5)
    assert not boot.onboard_control_sensors_health & prearm
    assert not boot.onboard_control_sensors_health & gps
    assert builder.home_position(snap, 0.5) is None
    ready = builder.sys_status(snap, 1.5)
    assert ready.onboard_control_sensors_health & prearm and ready.onboard_control_sensors_health & gps
    home = builder.home_position(snap, 1.5)
    assert home.latitude == pytest.approx(h.fleet.origin.ned_to_geodetic(h.pos())[0] * 1e7, abs=1)


def test_fast_frames_of_the_50hz_streams_equal_pymavlink_bytes():
    import numpy as np

    from sitl_bridge.autopilot.encoders import HOT_CLASSES, HOT_DTYPES, TelemetrySnapshot
    from sitl_bridge.mavlink.fastframe import frame_v2

    h = FleetHarness(n=5)
    rng = np.random.default_rng(3)
    b = h.fleet.batch
    b.pos_ned_m[:] = rng.uniform(-200, 200, (5, 3))
    b.vel_ned_m_s[:] = rng.uniform(-15, 15, (5, 3))
    b.vel_ned_m_s[0] = 0.0  # trailing zeros are truncated the same way
    b.accel_ned_m_s2[:] = rng.uniform(-3, 3, (5, 3))
    b.yaw_rad[:] = rng.uniform(-3.1, 3.1, 5)
    b.yaw_rate_rad_s[:] = rng.uniform(-1, 1, 5)
    snap = TelemetrySnapshot(b, h.fleet.origin, 12.345)
    for msgid, cls in HOT_CLASSES.items():
        assert HOT_DTYPES[msgid].itemsize == cls.unpacker.size
        for i in range(5):
            enc = mavlink.MAVLink(None, srcSystem=i + 1, srcComponent=1)
            enc.seq = 17
            reference = h.handlers[i].builder.build(msgid, snap, 12.345).pack(enc)
            assert frame_v2(cls, snap.payload(msgid, i), 17, i + 1, 1) == reference, cls.msgname


def test_the_parameters_the_px4_dialect_names_are_the_servers():
    table = ParamTable(default_specs(1, 30.0))
    for role, param in PX4.params.items():
        assert table.index_of(param.name) is not None, role
        if param.unit in ("m", "s"):
            assert re.search(rf", {param.unit}( |$)", table.spec(param.name).description), param.name


def test_the_mode_edge_reads_whichever_dialect_it_is_given():
    assert mode_from_custom_mode(ARDUPILOT.custom_mode("GUIDED"), ARDUPILOT) is FlightMode.OFFBOARD
    assert mode_from_set_mode(5, 0, ARDUPILOT) is FlightMode.HOLD  # LOITER
    assert custom_mode_of(FlightMode.RTL, ARDUPILOT) == 6
    assert mode_from_custom_mode(ARDUPILOT.custom_mode("STABILIZE"), ARDUPILOT) is FlightMode.MANUAL  # boot mode
    assert mode_from_custom_mode(ARDUPILOT.custom_mode("ACRO"), ARDUPILOT) is None  # not flown here
    with pytest.raises(ValueError, match="no mode for TAKEOFF"):
        custom_mode_of(FlightMode.TAKEOFF, ARDUPILOT)  # ArduCopter takes off in GUIDED: no such mode
