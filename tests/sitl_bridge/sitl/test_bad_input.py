"""Bad input never stops the server: random bytes, truncated frames, bad CRCs, wrong
lengths, unknown message ids and valid frames with mutated payloads and NaN fields, over
real UDP; afterwards a client still flies the vehicle and the counters show the rejects."""

import logging
import math
import socket
import struct

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink

from sitl_bridge.mavlink.framing import FrameDecoder
from tests.harness.sitl_harness import PX4_HOLD, MavClient, running_sitl

pytestmark = pytest.mark.network

CLIENT = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
FLOATS = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=32),
                   st.sampled_from([math.nan, math.inf, -math.inf, 0.0, 1.0, 1e30]))
COMMANDS = st.sampled_from([400, 22, 21, 20, 17, 176, 192, 511, 510, 512, 520, 246, 178, 31000, 0, 65535])


def pack(msg: mavlink.MAVLink_message) -> bytes:
    frame = msg.pack(CLIENT)
    CLIENT.seq = (CLIENT.seq + 1) & 0xFF
    return frame


@st.composite
def valid_frames(draw: st.DrawFn) -> bytes:
    """Well-formed frames (right CRC) with hostile field values, mostly aimed at sysid 1."""
    target = draw(st.sampled_from([0, 1, 1, 1, 2, 255]))
    kind = draw(st.integers(0, 4))
    if kind == 0:
        return pack(mavlink.MAVLink_command_long_message(target, draw(st.integers(0, 255)), draw(COMMANDS),
                                                         draw(st.integers(0, 255)), *[draw(FLOATS) for _ in range(7)]))
    if kind == 1:
        return pack(mavlink.MAVLink_set_position_target_local_ned_message(
            draw(st.integers(0, 2**32 - 1)), target, 1, draw(st.integers(0, 255)), draw(st.integers(0, 65535)),
            *[draw(FLOATS) for _ in range(11)]))
    if kind == 2:
        name = draw(st.sampled_from(["MIS_TAKEOFF_ALT", "GF_ACTION", "NOPE"]) | st.text(max_size=16))
        return pack(mavlink.MAVLink_param_set_message(target, 1, name.encode("utf-8")[:16], draw(FLOATS),
                                                      draw(st.integers(0, 255))))
    if kind == 3:
        return pack(mavlink.MAVLink_set_mode_message(target, draw(st.integers(0, 255)),
                                                     draw(st.integers(0, 2**32 - 1))))
    return pack(mavlink.MAVLink_mission_request_list_message(target, 1, draw(st.integers(0, 255))))


@st.composite
def hostile_datagrams(draw: st.DrawFn) -> bytes:
    frame = draw(valid_frames())
    how = draw(st.sampled_from(["random", "truncate", "crc", "length", "msgid", "mutate", "valid", "concat"]))
    if how == "random":
        return draw(st.binary(min_size=1, max_size=300))
    raw = bytearray(frame)
    if how == "truncate":
        return bytes(raw[: draw(st.integers(1, len(raw) - 1))])
    if how == "crc":
        raw[-1] ^= draw(st.integers(1, 255))
    elif how == "length":
        raw[1] = draw(st.integers(0, 255))
    elif how == "msgid":
        raw[7], raw[8], raw[9] = draw(st.integers(0, 255)), draw(st.integers(0, 255)), draw(st.integers(0, 255))
    elif how == "mutate":
        i = draw(st.integers(10, len(raw) - 3))
        raw[i] = draw(st.integers(0, 255))
    elif how == "concat":
        return draw(st.binary(max_size=40)) + frame + bytes(raw[: len(raw) // 2]) + frame
    return bytes(raw)


@given(st.lists(hostile_datagrams(), min_size=1, max_size=5))
@settings(max_examples=300, deadline=None)
def test_decoder_never_raises_and_finds_the_good_frames(datagrams):
    decoder = FrameDecoder()
    for data in datagrams:
        for msg in decoder.decode(data):
            assert msg.get_type() != "BAD_DATA"
    good = pack(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
    assert [m.get_type() for m in decoder.decode(b"".join(datagrams[:1]) + good)][-1] == "HEARTBEAT"


@pytest.fixture(scope="module")
def hostile_target():
    client = MavClient()
    with running_sitl([client.port], speed=4.0) as server:
        client.conn.wait_heartbeat(timeout=10)
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            yield server, client, sock
        finally:
            sock.close()
            client.close()


@given(st.lists(hostile_datagrams(), min_size=1, max_size=8))
@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
def test_hostile_datagrams_over_udp(hostile_target, datagrams):
    server, _, sock = hostile_target
    address = server.addresses()[0]
    for data in datagrams:
        sock.sendto(data, address)


def test_server_survives_counts_and_still_flies(hostile_target, caplog):
    server, client, sock = hostile_target
    for data in (b"\xfd\x09", b"\xfe" * 50, struct.pack("<Q", 7) * 20):  # a few more, in case
        sock.sendto(data, server.addresses()[0])
    client.wait_type("HEARTBEAT")
    rejects = server.rejects()
    assert rejects.total() > 0
    for kind in ("bad_crc", "truncated", "garbage_bytes"):
        assert rejects[kind] > 0, kind
    with caplog.at_level(logging.INFO, logger="sitl_bridge.sitl.server"):
        server.log_stats(logging.INFO)
    assert "bad_crc=" in caplog.text
    # The random commands may have armed, flown or rebooted it: take it back and fly.
    ARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM
    assert client.command(ARM, 0, 21196) == mavlink.MAV_RESULT_ACCEPTED
    client.wait_type("EXTENDED_SYS_STATE", lambda m: m.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND)
    assert client.command(mavlink.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1) == mavlink.MAV_RESULT_ACCEPTED
    client.conn.param_set_send("MIS_TAKEOFF_ALT", 3.0, mavlink.MAV_PARAM_TYPE_REAL32)
    client.wait_type("PARAM_VALUE", lambda m: m.param_id == "MIS_TAKEOFF_ALT" and m.param_value == 3.0)
    client.conn.param_set_send("MPC_TKO_SPEED", 1.5, mavlink.MAV_PARAM_TYPE_REAL32)
    client.wait_type("SYS_STATUS", lambda m: m.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_PREARM_CHECK)
    assert client.command(ARM, 1) == mavlink.MAV_RESULT_ACCEPTED
    assert client.command(mavlink.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 7)) == mavlink.MAV_RESULT_ACCEPTED
    client.wait_type("HEARTBEAT", lambda m: m.custom_mode == PX4_HOLD and m.base_mode & 128, timeout_s=20)
    alt = client.wait_type("GLOBAL_POSITION_INT").relative_alt / 1000.0
    assert alt == pytest.approx(3.0, abs=0.4)
