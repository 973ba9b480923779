"""The explored map on the wire (``explored_map`` of ``swarmsearch.team/2``): round trips, and a
wrong shape, a truncated, garbled or oversized map refused with the field named."""

from __future__ import annotations

import base64
import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sitl_bridge.bus.messages import MessageError, MessageLimits, TeamMessage, VisitMap, decode_team, encode
from sitl_bridge.bus.visit_map import encoded_length

NOW = 1_700_000_000.0
PAPER_GRID = (14, 14, 3)


def team_with_map(visit_map: VisitMap | None) -> TeamMessage:
    return TeamMessage(uav=1, seq=3, stamp_s=NOW, pos_ned_m=(1.0, 2.0, -3.0), vel_ned_m_s=(0.0, 0.0, 0.0),
                       status="searching", explored_map=visit_map)


def payload_with(explored_map: object) -> bytes:
    obj = team_with_map(None).to_json()
    obj["explored_map"] = explored_map
    return json.dumps(obj).encode()


PAPER_LIMITS = MessageLimits(grid_shape=PAPER_GRID)


def refused(payload: bytes, limits: MessageLimits = PAPER_LIMITS) -> MessageError:
    with pytest.raises(MessageError) as info:
        decode_team(payload, limits=limits)
    return info.value


def wire_of(grid: np.ndarray) -> dict:
    return VisitMap.from_explored(grid).to_wire()


@pytest.mark.parametrize("shape", [(14, 14, 3), (20, 20, 3), (40, 40, 3), (1, 1, 1), (3, 5, 7)])
def test_round_trip_keeps_every_explored_cell(shape) -> None:
    rng = np.random.default_rng(sum(shape))
    visits = rng.integers(0, 4, size=shape) * (rng.random(shape) < 0.3)
    msg = team_with_map(VisitMap.from_explored(visits))
    decoded = decode_team(encode(msg), limits=MessageLimits(grid_shape=shape))
    assert decoded == msg
    assert np.array_equal(decoded.explored_map.explored(), visits > 0)
    assert decoded.explored_map.n_explored == int(np.count_nonzero(visits))
    assert len(msg.explored_map.to_wire()["bits"]) == encoded_length(shape)


def test_the_bit_of_a_cell_is_its_c_order_index_most_significant_bit_first() -> None:
    grid = np.zeros(PAPER_GRID, bool)
    grid[1, 2, 0] = True  # k = (1*14 + 2)*3 + 0 = 48: byte 6, bit 7
    grid[13, 13, 2] = True  # k = 587, the last cell: byte 73, bit 7 - 587 % 8 = 4
    raw = VisitMap.from_explored(grid).bits
    assert len(raw) == 74 and raw[6] == 0x80 and raw[73] == 0x10
    assert sum(bin(b).count("1") for b in raw) == 2


def test_a_map_of_another_grid_is_refused() -> None:
    err = refused(encode(team_with_map(VisitMap.from_explored(np.ones((20, 20, 3))))))
    assert (err.reason, err.field) == ("invalid", "explored_map.shape")
    assert "[20, 20, 3]" in str(err) and "[14, 14, 3]" in str(err)


@pytest.mark.parametrize("shape", [[14, 14], [14, 14, 3, 1], [14, 0, 3], [14, -1, 3], [14.0, 14, 3],
                                   [True, 14, 3], "14x14x3", None])
def test_malformed_shapes_are_refused(shape) -> None:
    good = wire_of(np.zeros(PAPER_GRID))
    err = refused(payload_with({"shape": shape, "bits": good["bits"]}), MessageLimits())
    assert (err.reason, err.field) == ("invalid", "explored_map.shape")


def test_truncated_or_padded_out_bits_are_refused() -> None:
    bits = wire_of(np.ones(PAPER_GRID))["bits"]
    for text in (bits[:-4], bits[:-1], bits[:10], "", bits + "AAAA"):
        err = refused(payload_with({"shape": list(PAPER_GRID), "bits": text}))
        assert (err.reason, err.field) == ("invalid", "explored_map.bits"), text
        assert "characters" in str(err)


@pytest.mark.parametrize("bits, detail", [
    ("!" * 100, "not base64"),
    ("é" * 100, "not base64"),
    ("A" * 99 + "\n", "not base64"),
    ("A" * 98 + "==", "canonical"),  # 73 bytes, where the grid packs into 74
    ("A" * 98 + "B=", "canonical"),  # spare bits of the last base64 character set
    (base64.b64encode(b"\x00" * 73 + b"\x01").decode(), "past the last cell"),
])
def test_garbage_bits_are_refused_with_the_reason(bits, detail) -> None:
    assert len(bits) == encoded_length(PAPER_GRID)
    err = refused(payload_with({"shape": list(PAPER_GRID), "bits": bits}))
    assert (err.reason, err.field) == ("invalid", "explored_map.bits") and detail in str(err)


@pytest.mark.parametrize("value, field", [
    (12, "explored_map"), ([1, 2], "explored_map"), ("AAAA", "explored_map"),
    ({"shape": list(PAPER_GRID)}, "explored_map.bits"), ({"bits": "AAAA"}, "explored_map.shape"),
    ({"shape": list(PAPER_GRID), "bits": 7}, "explored_map.bits"),
])
def test_a_map_that_is_not_a_map_object_is_refused(value, field) -> None:
    err = refused(payload_with(value))
    assert (err.reason, err.field) == ("invalid", field)


def test_unknown_keys_in_a_map_are_refused() -> None:
    obj = {**wire_of(np.zeros(PAPER_GRID)), "counts": [1, 2]}
    err = refused(payload_with(obj))
    assert (err.reason, err.field) == ("invalid", "explored_map.counts")


def test_null_or_absent_map_is_none() -> None:
    assert decode_team(payload_with(None)).explored_map is None
    assert "explored_map" not in encode(team_with_map(None)).decode()


def test_oversized_maps_are_refused_by_cell_count_and_by_payload_size() -> None:
    limits = MessageLimits(max_map_cells=1000)
    err = refused(encode(team_with_map(VisitMap.from_explored(np.ones((11, 10, 10))))), limits)
    assert (err.reason, err.field) == ("invalid", "explored_map.shape") and "1000" in str(err)
    # a shape that claims a huge grid is refused before its bits are looked at
    err = refused(payload_with({"shape": [100000, 100000, 100000], "bits": "AAAA"}), MessageLimits())
    assert (err.reason, err.field) == ("invalid", "explored_map.shape")
    # the default cell limit fits the payload limit; a receiver that allows more cells still
    # refuses a map whose base64 does not fit max_bytes, before parsing it
    roomy = MessageLimits(max_map_cells=2**20)
    huge = team_with_map(VisitMap.from_explored(np.ones((80, 80, 80))))
    err = refused(encode(huge, MessageLimits(max_map_cells=2**20, max_bytes=10**6)), roomy)
    assert (err.reason, err.field) == ("oversized", "payload")
    with pytest.raises(MessageError):  # a sender learns of it at once
        encode(huge, roomy)
    assert len(encode(team_with_map(VisitMap.from_explored(np.ones((64, 64, 64)))))) < MessageLimits().max_bytes


def test_the_value_type_refuses_inconsistent_maps() -> None:
    with pytest.raises(ValueError, match="packs into 74 bytes"):
        VisitMap(PAPER_GRID, b"\x00" * 73)
    with pytest.raises(ValueError, match="3 positive integers"):
        VisitMap((14, 14), b"")
    with pytest.raises(ValueError, match="3 axes"):
        VisitMap.from_explored(np.zeros((14, 14)))


json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False, allow_infinity=False)
    | st.text(max_size=120),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.sampled_from(["shape", "bits", "x"]), inner,
                                                                 max_size=3),
    max_leaves=12)


@settings(max_examples=300, deadline=None)
@given(json_values)
def test_any_map_value_is_accepted_or_refused_cleanly(value) -> None:
    try:
        msg = decode_team(payload_with(value), limits=MessageLimits(grid_shape=PAPER_GRID))
    except MessageError as err:
        assert err.reason == "invalid" and err.field.startswith("explored_map")
        return
    assert msg.explored_map is None or msg.explored_map.shape == PAPER_GRID
    assert encode(msg)


@settings(max_examples=200, deadline=None)
@given(st.binary(min_size=74, max_size=74), st.integers(0, 99), st.characters())
def test_a_garbled_character_is_refused_or_decodes_to_a_valid_map(raw, at, char) -> None:
    text = base64.b64encode(raw[:-1] + bytes([raw[-1] & 0xF0])).decode()  # spare bits 0: a valid map
    garbled = text[:at] + char + text[at + 1:]
    try:
        msg = decode_team(payload_with({"shape": list(PAPER_GRID), "bits": garbled}),
                          limits=MessageLimits(grid_shape=PAPER_GRID))
    except MessageError as err:
        assert (err.reason, err.field) == ("invalid", "explored_map.bits")
        return
    assert msg.explored_map.to_wire()["bits"] == garbled


def test_a_map_read_back_from_a_report_is_checked_as_on_receipt() -> None:
    grid = np.zeros(PAPER_GRID, bool)
    grid[3, 4, 1] = True
    wire = VisitMap.from_explored(grid).to_wire()
    assert np.array_equal(VisitMap.from_wire(json.loads(json.dumps(wire))).explored(), grid)
    for bad in ({**wire, "bits": wire["bits"][:-4]}, {**wire, "shape": [14, 14]}, {"bits": wire["bits"]},
                {**wire, "extra": 1}, {**wire, "shape": [14, 14, 3.0]}, [1, 2]):
        with pytest.raises(ValueError):
            VisitMap.from_wire(bad)
