"""Wire messages: round trips, and every kind of hostile input refused with the field named."""

from __future__ import annotations

import json

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sitl_bridge.bus import topics as keys
from sitl_bridge.bus.messages import (
    MessageError,
    MessageLimits,
    ObstacleTruth,
    RadarDetection,
    RadarMessage,
    TargetReport,
    TargetTruth,
    TeamMessage,
    VehicleTruth,
    WorldMessage,
    decode_radar,
    decode_team,
    decode_world,
    encode,
)

NOW = 1_700_000_000.0


def radar_msg() -> RadarMessage:
    return RadarMessage(stamp_s=NOW, uav=1, detections=(
        RadarDetection("obstacle", (70.0, 60.0, -25.0), 0.5, vel_ned_m_s=(0.0, 2.0, 0.0),
                       vel_sigma_m_s=0.4, radius_m=5.0, sensor_id=7),
        RadarDetection("target", (130.0, 20.0, -15.0), 0.5),
    ))


def team_msg(**over) -> TeamMessage:
    base = dict(uav=2, seq=41, stamp_s=NOW, pos_ned_m=(10.0, 80.0, -20.0), vel_ned_m_s=(4.0, 0.0, 0.0),
                status="searching", mission_complete=False,
                targets_found=(TargetReport((130.0, 20.0, -15.0)), TargetReport((1.0, 2.0, -3.0), id="t1")),
                explored=((8, 13, 2, 1), (8, 12, 2, 2)))
    base.update(over)
    return TeamMessage(**base)


def team_obj(**over) -> dict:
    obj = team_msg().to_json()
    obj.update(over)
    return obj


def raw(obj: dict) -> bytes:
    return json.dumps(obj).encode()


def refused(decoder, payload, **kw) -> MessageError:
    with pytest.raises(MessageError) as info:
        decoder(payload, **kw)
    return info.value


# ----------------------------------------------------------------------------- round trips


def test_radar_round_trip_is_exact_and_utf8_json():
    msg = radar_msg()
    payload = encode(msg)
    assert json.loads(payload.decode("utf-8"))["schema"] == "swarmsearch.radar/1"
    assert decode_radar(payload, now_s=NOW, key=keys.radar_key("s1", 1)) == msg


def test_team_round_trip_is_exact():
    msg = team_msg()
    assert decode_team(encode(msg), now_s=NOW + 1.0, key=keys.team_key("s1", 2)) == msg


def test_world_round_trip_is_exact():
    msg = WorldMessage(stamp_s=NOW, vehicles=(VehicleTruth(0, (1.0, 2.0, -3.0), (0.0, 0.0, 0.0)),),
                       obstacles=(ObstacleTruth((5.0, 5.0, -5.0), (1.0, 0.0, 0.0), 5.0),),
                       targets=(TargetTruth((9.0, 9.0, -9.0), True),))
    assert decode_world(encode(msg), now_s=NOW) == msg


def test_optional_fields_may_be_absent_or_null():
    obj = radar_msg().to_json()
    obj["detections"][0].update(vel_ned_m_s=None, radius_m=None, sensor_id=None, vel_sigma_m_s=None)
    det = decode_radar(raw(obj)).detections[0]
    assert det.vel_ned_m_s is None and det.radius_m is None and det.sensor_id is None
    assert decode_radar(raw(obj)).detections[1].vel_ned_m_s is None


def test_encode_refuses_what_receivers_would_refuse():
    with pytest.raises(MessageError) as info:
        encode(team_msg(pos_ned_m=(float("nan"), 0.0, 0.0)))
    assert info.value.reason == "invalid"
    with pytest.raises(MessageError) as info:
        encode(team_msg(status="flying"))
    assert info.value.field == "status"


# ----------------------------------------------------------------------------- hostile input


@pytest.mark.parametrize("payload, reason, field", [
    (b"\xff\xfe not utf-8", "decode", "payload"),
    (b"{not json", "decode", "payload"),
    (b"", "decode", "payload"),
    (b"[1, 2, 3]", "decode", "payload"),
    (b'"a string"', "decode", "payload"),
    (b"[" * 5000 + b"]" * 5000, "decode", "payload"),
    (b'{"schema": "swarmsearch.team/2", "schema": "swarmsearch.team/2"}', "decode", "payload"),
])
def test_undecodable_payloads(payload, reason, field):
    err = refused(decode_team, payload)
    assert (err.reason, err.field) == (reason, field)


@pytest.mark.parametrize("schema, detail", [
    (None, "must be a string"),
    (5, "must be a string"),
    ("swarmsearch.radar/1", "expected"),
    ("swarmsearch.team/1", "version '1'"),  # before explored_map: every agent of a swarm runs one build
    ("swarmsearch.team/3", "version '3'"),
    ("swarmsearch.team", "version ''"),
])
def test_wrong_schema_or_version(schema, detail):
    obj = team_obj()
    if schema is None:
        del obj["schema"]
    else:
        obj["schema"] = schema
    err = refused(decode_team, raw(obj))
    assert err.reason == "schema" and err.field == "schema" and detail in str(err)


def test_missing_and_extra_fields_are_named():
    obj = team_obj()
    del obj["seq"]
    err = refused(decode_team, raw(obj))
    assert (err.reason, err.field) == ("invalid", "seq") and "missing" in str(err)
    err = refused(decode_team, raw(team_obj(admin=True)))
    assert (err.reason, err.field) == ("invalid", "admin") and "not a known field" in str(err)
    obj = radar_msg().to_json()
    obj["detections"][1]["colour"] = "red"
    err = refused(decode_radar, raw(obj))
    assert err.field == "detections[1].colour"


@pytest.mark.parametrize("field, value, named", [
    ("uav", True, "uav"),
    ("uav", 2.0, "uav"),
    ("uav", -1, "uav"),
    ("seq", "41", "seq"),
    ("stamp_s", "now", "stamp_s"),
    ("stamp_s", -5.0, "stamp_s"),
    ("pos_ned_m", [1.0, 2.0], "pos_ned_m"),
    ("pos_ned_m", [1.0, 2.0, "3"], "pos_ned_m[2]"),
    ("pos_ned_m", [1.0, 2.0, 1e9], "pos_ned_m[2]"),
    ("vel_ned_m_s", [1.0, 2.0, 1e4], "vel_ned_m_s[2]"),
    ("vel_ned_m_s", [1.0, 2.0, 10**400], "vel_ned_m_s[2]"),
    ("stamp_s", 10**400, "stamp_s"),
    ("seq", 10**400, "seq"),
    ("vel_ned_m_s", None, "vel_ned_m_s"),
    ("status", "flying", "status"),
    ("mission_complete", 1, "mission_complete"),
    ("frame", "world", "frame"),
    ("targets_found", {"a": 1}, "targets_found"),
    ("targets_found", [{"pos_ned_m": [1, 2, 3], "id": 1.5}], "targets_found[0].id"),
    ("targets_found", [[1, 2, 3]], "targets_found[0]"),
    ("explored", [[1, 2, 3]], "explored[0]"),
    ("explored", [[1, 2, 3, 0]], "explored[0]"),
    ("explored", [[-1, 2, 3, 1]], "explored[0]"),
    ("explored", [[1, 2, True, 1]], "explored[0]"),
])
def test_wrong_types_and_ranges_name_the_field(field, value, named):
    err = refused(decode_team, raw(team_obj(**{field: value})))
    assert err.reason == "invalid"
    assert err.field == named, str(err)


@pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity"])
def test_nan_and_infinity_literals_are_refused(literal):
    text = encode(team_msg()).decode().replace('"stamp_s":1700000000.0', f'"stamp_s":{literal}')
    assert literal in text
    err = refused(decode_team, text.encode())
    assert err.reason == "decode" and "not allowed" in str(err)


def test_overflowing_number_literal_is_refused():
    text = encode(team_msg()).decode().replace('"stamp_s":1700000000.0', '"stamp_s":1e400')
    err = refused(decode_team, text.encode())
    assert err.reason == "decode" and "finite" in str(err)


def test_detection_fields_are_checked():
    obj = radar_msg().to_json()
    obj["detections"][0]["pos_sigma_m"] = 0.0
    assert refused(decode_radar, raw(obj)).field == "detections[0].pos_sigma_m"
    obj = radar_msg().to_json()
    obj["detections"][0]["kind"] = "bird"
    assert refused(decode_radar, raw(obj)).field == "detections[0].kind"
    obj = radar_msg().to_json()
    obj["detections"][0]["sensor_id"] = "x" * 65
    assert refused(decode_radar, raw(obj)).field == "detections[0].sensor_id"


def test_oversized_payload_refused_before_parsing():
    limits = MessageLimits(max_bytes=256)
    payload = encode(team_msg(explored=tuple((i, 0, 0, 1) for i in range(40))))
    assert len(payload) > 256
    err = refused(decode_team, payload, limits=limits)
    assert (err.reason, err.field) == ("oversized", "payload")
    err = refused(decode_team, b"x" * 300, limits=limits)  # not even JSON: size is checked first
    assert err.reason == "oversized"


def test_too_many_items_refused():
    limits = MessageLimits(max_items=1, max_cells=1)
    err = refused(decode_radar, encode(radar_msg()), limits=limits)
    assert err.field == "detections" and "limit of 1" in str(err)
    err = refused(decode_team, encode(team_msg(targets_found=())), limits=limits)
    assert err.field == "explored"


def test_cells_outside_the_scenario_grid_refused():
    limits = MessageLimits(grid_shape=(14, 14, 3))
    ok = team_msg(explored=((13, 13, 2, 1),))
    assert decode_team(encode(ok), limits=limits).explored == ((13, 13, 2, 1),)
    err = refused(decode_team, encode(team_msg(explored=((0, 0, 3, 1),))), limits=limits)
    assert err.field == "explored[0]" and "outside the grid" in str(err)


def test_stale_and_future_dated_messages():
    limits = MessageLimits(max_age_s=2.0, max_future_s=0.5)
    payload = encode(team_msg())
    assert decode_team(payload, now_s=NOW + 1.9, limits=limits).seq == 41
    assert decode_team(payload, now_s=NOW - 0.4, limits=limits).seq == 41
    err = refused(decode_team, payload, now_s=NOW + 2.5, limits=limits)
    assert (err.reason, err.field) == ("stale", "stamp_s")
    err = refused(decode_team, payload, now_s=NOW - 0.6, limits=limits)
    assert (err.reason, err.field) == ("future", "stamp_s")
    assert refused(decode_radar, encode(radar_msg()), now_s=NOW + 10).reason == "stale"


def test_sender_must_match_the_key():
    payload = encode(team_msg(uav=2))
    err = refused(decode_team, payload, key=keys.team_key("s1", 3))
    assert (err.reason, err.field) == ("spoofed", "uav")
    err = refused(decode_radar, encode(radar_msg()), key=keys.radar_key("s1", 0))
    assert err.reason == "spoofed"
    err = refused(decode_team, payload, key=keys.radar_key("s1", 2))
    assert err.reason == "bad_key"
    err = refused(decode_team, payload, key="other/s1/uav/2/team")
    assert err.reason == "bad_key"


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=300))
def test_random_bytes_only_ever_raise_message_error(data):
    for decoder in (decode_radar, decode_team, decode_world):
        with pytest.raises(MessageError):
            decoder(data)


json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False) | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=4),
    max_leaves=20)


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(sorted(team_msg().to_json())), json_values)
def test_any_field_mutation_is_accepted_or_refused_cleanly(field, value):
    obj = team_obj(**{field: value})
    try:
        msg = decode_team(json.dumps(obj).encode())
    except MessageError as err:
        assert err.reason in ("invalid", "schema", "decode")
        return
    assert encode(msg)  # whatever got through is a valid message


# ----------------------------------------------------------------------------- keys


def test_keys_and_their_parser():
    assert keys.radar_key("alpha", 3) == "swarmsearch/alpha/uav/3/radar"
    assert keys.team_key("alpha", 0) == "swarmsearch/alpha/uav/0/team"
    assert keys.liveliness_key("alpha", 12) == "swarmsearch/alpha/uav/12/alive"
    assert keys.world_key("alpha") == "swarmsearch/alpha/world"
    assert keys.uav_wildcard("alpha", "team") == "swarmsearch/alpha/uav/*/team"
    assert keys.parse_uav_key("swarmsearch/a-b.c_1/uav/12/team") == ("a-b.c_1", 12, "team")


@pytest.mark.parametrize("swarm_id", ["", "a*b", "a/b", "$x", "a b", "tab\t", "**", "x" * 65, "..", "é"])
def test_bad_swarm_ids_refused(swarm_id):
    with pytest.raises(keys.SwarmKeyError):
        keys.team_key(swarm_id, 0)


@pytest.mark.parametrize("key", ["swarmsearch/a/uav/01/team", "swarmsearch/a/uav/-1/team",
                                 "swarmsearch/a/uav/1/teams", "swarmsearch/a/uav/1",
                                 "swarmsearch/a*/uav/1/team",
                                 "swarmsearch/a/uav/1/team/x", "other/a/uav/1/team"])
def test_bad_keys_refused(key):
    with pytest.raises(keys.SwarmKeyError):
        keys.parse_uav_key(key)


def test_bad_uav_index_refused():
    with pytest.raises(keys.SwarmKeyError):
        keys.team_key("a", -1)
    with pytest.raises(keys.SwarmKeyError):
        keys.radar_key("a", True)
