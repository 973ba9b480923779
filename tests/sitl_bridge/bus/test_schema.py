"""The declarative message layer: what a declaration generates, and declarations it refuses."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass

import pytest

from sitl_bridge.bus import topics
from sitl_bridge.bus.messages import RadarDetection, RadarMessage, TargetReport, TeamMessage, WorldMessage
from sitl_bridge.bus.schema import (
    Boolean,
    Choice,
    Constant,
    Identifier,
    Integer,
    Items,
    Number,
    Vector3,
    VisitCells,
    WireObject,
    decode_message,
    field_table,
    layout_of,
    message_for_topic,
    message_types,
    wire_field,
    wire_message,
    wire_struct,
)
from sitl_bridge.bus.wire import DEFAULT_LIMITS, Fields, MessageError, MessageLimits


@wire_struct
@dataclass(frozen=True)
class Leaf(WireObject):
    name: str = wire_field(Choice(("a", "b")))
    tag: int | str | None = wire_field(Identifier(), optional=True, none_as_null=True)


@wire_struct
@dataclass(frozen=True)
class Probe(WireObject):
    """A struct with one field of every kind (not a message: nothing is registered)."""

    count: int = wire_field(Integer(1, "max_items"))
    label: str = wire_field(Constant("probe"))
    speed_m_s: float = wire_field(Number(0.0, "max_speed_m_s", lo_open=True), unit="m/s")
    pos_m: tuple[float, float, float] = wire_field(Vector3(10.0), unit="m")
    flag: bool = wire_field(Boolean(), default=True)
    leaves: tuple[Leaf, ...] = wire_field(Items(Leaf, max_len=2), default=())
    cells: tuple[tuple[int, int, int, int], ...] = wire_field(VisitCells(), default=())
    note_s: float | None = wire_field(Number(0.0, 5.0), unit="s", optional=True)


def read_probe(obj: dict, limits: MessageLimits = DEFAULT_LIMITS) -> Probe:
    return layout_of(Probe).read(Fields(obj, ""), limits)


def probe_error(obj: dict, limits: MessageLimits = DEFAULT_LIMITS) -> MessageError:
    with pytest.raises(MessageError) as info:
        read_probe(obj, limits)
    return info.value


def test_a_declaration_generates_the_encoder_in_declaration_order() -> None:
    probe = Probe(count=2, speed_m_s=3.5, pos_m=(1.0, 2.0, 3.0), leaves=(Leaf("a"), Leaf("b", tag=7)),
                  cells=((1, 2, 3, 4),))
    assert probe.label == "probe"
    assert json.dumps(probe.to_json()) == json.dumps({
        "count": 2, "label": "probe", "speed_m_s": 3.5, "pos_m": [1.0, 2.0, 3.0], "flag": True,
        "leaves": [{"name": "a", "tag": None}, {"name": "b", "tag": 7}], "cells": [[1, 2, 3, 4]]})  # note_s left out
    assert read_probe(json.loads(json.dumps(probe.to_json()))) == probe
    assert read_probe({**probe.to_json(), "note_s": None}) == probe  # optional: absent or null


@pytest.mark.parametrize("field, value, named, detail", [
    ("count", 0, "count", "must be in [1, 512]"),
    ("count", 513, "count", "must be in [1, 512]"),
    ("label", "other", "label", "must be one of ['probe']"),
    ("speed_m_s", 0.0, "speed_m_s", "must be in (0, 200]"),
    ("pos_m", [1.0, 2.0, 11.0], "pos_m[2]", "magnitude must be <= 10"),
    ("flag", "yes", "flag", "must be true or false"),
    ("leaves", [{"name": "c"}], "leaves[0].name", "must be one of"),
    ("leaves", [{"name": "a", "tag": 1.5}], "leaves[0].tag", "an integer, a string or null"),
    ("leaves", [{"name": "a"}] * 3, "leaves", "more than the limit of 2"),
    ("cells", [[0, 0, 0, 0]], "cells[0]", "count must be in"),
    ("note_s", 6.0, "note_s", "must be in [0, 5]"),
    ("extra", 1, "extra", "is not a known field"),
])
def test_the_generated_decoder_names_the_field(field: str, value: object, named: str, detail: str) -> None:
    obj = Probe(count=1, speed_m_s=1.0, pos_m=(0.0, 0.0, 0.0)).to_json()
    obj[field] = value
    err = probe_error(obj)
    assert (err.reason, err.field) == ("invalid", named)
    assert detail in str(err)


def test_bounds_named_after_limits_follow_the_receivers_limits() -> None:
    obj = Probe(count=5, speed_m_s=50.0, pos_m=(0.0, 0.0, 0.0)).to_json()
    assert read_probe(obj).count == 5
    assert probe_error(obj, MessageLimits(max_items=4)).field == "count"
    assert probe_error(obj, MessageLimits(max_speed_m_s=49.0)).field == "speed_m_s"


def test_missing_required_field_is_named_and_a_default_is_not_a_wire_default() -> None:
    obj = Probe(count=1, speed_m_s=1.0, pos_m=(0.0, 0.0, 0.0)).to_json()
    del obj["flag"]  # defaulted in Python, required on the wire
    err = probe_error(obj)
    assert (err.field, "missing" in str(err)) == ("flag", True)


def test_every_message_has_its_topic_and_every_put_topic_its_message() -> None:
    declared = {layout_of(cls).topic_name: cls for cls in message_types()}
    assert len(declared) == len(message_types())  # one message per topic
    assert declared.items() >= {"radar": RadarMessage, "team": TeamMessage, "world": WorldMessage}.items()
    put_topics = {t.name for t in topics.TOPICS if t.kind == topics.PUT}
    assert set(declared) == put_topics
    for name, cls in declared.items():
        assert message_for_topic(name) is cls
    with pytest.raises(KeyError):
        message_for_topic("alive")  # a liveliness token carries no message


def _all_layouts() -> list[type]:
    seen: list[type] = []

    def visit(cls: type) -> None:
        if cls in seen:
            return
        seen.append(cls)
        for fld in layout_of(cls).fields:
            if isinstance(fld.spec.kind, Items):
                visit(fld.spec.kind.of)
    for cls in message_types():
        visit(cls)
    return seen


@pytest.mark.parametrize("suffix, unit", [("_m", "m"), ("_m_s", "m/s"), ("_s", "s")])
def test_field_names_carry_the_declared_unit(suffix: str, unit: str) -> None:
    checked = 0
    for cls in _all_layouts():
        for row in field_table(cls):
            name = row["name"]
            if name.endswith(suffix) and not (suffix == "_s" and name.endswith("_m_s")):
                assert row["unit"] == unit, f"{cls.__name__}.{name}"
                checked += 1
    assert checked >= 2
    assert {c.__name__ for c in _all_layouts()} >= {"RadarDetection", "TargetReport", "VehicleTruth"}


def test_field_table_describes_a_message() -> None:
    rows = {row["name"]: row for row in field_table(RadarDetection)}
    assert list(rows) == ["kind", "pos_ned_m", "pos_sigma_m", "vel_ned_m_s", "vel_sigma_m_s", "radius_m",
                          "sensor_id"]
    assert rows["pos_sigma_m"]["type"] == "number in (0.0, max_sigma_m]" and rows["pos_sigma_m"]["unit"] == "m"
    assert rows["vel_ned_m_s"]["optional"] is True and rows["kind"]["type"] == "obstacle | target"


def test_decode_message_is_what_the_named_decoders_use() -> None:
    payload = TeamMessage(uav=1, seq=3, stamp_s=5.0, pos_ned_m=(0.0, 0.0, 0.0), vel_ned_m_s=(0.0, 0.0, 0.0),
                          status="done", targets_found=(TargetReport((1.0, 2.0, 3.0)),)).to_json()
    msg = decode_message(TeamMessage, json.dumps(payload).encode(), key=topics.team_key("s", 1))
    assert msg.targets_found[0].pos_ned_m == (1.0, 2.0, 3.0)
    with pytest.raises(MessageError) as info:
        decode_message(WorldMessage, json.dumps({"schema": "swarmsearch.world/1", "stamp_s": 1.0, "frame": "local_ned",
                                                 "vehicles": [], "obstacles": [], "targets": []}),
                       key=topics.team_key("s", 1))
    assert info.value.reason == "bad_key"


# ----------------------------------------------------------------------------- refused declarations


def test_a_field_without_a_wire_declaration_is_refused() -> None:
    with pytest.raises(TypeError, match=r"Bare\.x has no wire declaration"):
        @wire_struct
        @dataclass(frozen=True)
        class Bare(WireObject):
            x: int = 0


def test_a_class_that_is_not_a_wire_dataclass_is_refused() -> None:
    with pytest.raises(TypeError, match="frozen @dataclass subclass of WireObject"):
        @wire_struct
        class NotADataclass(WireObject):
            pass
    with pytest.raises(TypeError, match="frozen @dataclass subclass of WireObject"):
        @wire_struct
        @dataclass(frozen=True)
        class NoBase:
            x: int = wire_field(Integer(0, 1))


def test_a_list_of_undeclared_entries_is_refused() -> None:
    @dataclass(frozen=True)
    class Undeclared(WireObject):
        x: int = wire_field(Integer(0, 1))

    with pytest.raises(TypeError, match="Undeclared is not declared"):
        @wire_struct
        @dataclass(frozen=True)
        class Holder(WireObject):
            entries: tuple[Undeclared, ...] = wire_field(Items(Undeclared), default=())


def test_bad_message_declarations_are_refused_before_registering() -> None:
    before = message_types()
    with pytest.raises(ValueError, match="declared twice"):
        @wire_message("swarmsearch.team/2", topic="team")
        @dataclass(frozen=True)
        class TeamAgain(WireObject):
            uav: int = wire_field(Integer(0, 1))
    with pytest.raises(ValueError, match="needs a 'uav' field"):
        @wire_message("swarmsearch.nouav/1", topic="radar")
        @dataclass(frozen=True)
        class NoUav(WireObject):
            stamp_s: float = wire_field(Number(0.0, 1.0), unit="s")
    with pytest.raises(ValueError, match="carries a liveliness"):
        @wire_message("swarmsearch.alive/1", topic="alive")
        @dataclass(frozen=True)
        class Alive(WireObject):
            uav: int = wire_field(Integer(0, 1))
    with pytest.raises(topics.SwarmKeyError, match="topic must be one of"):
        @wire_message("swarmsearch.nowhere/1", topic="nowhere")
        @dataclass(frozen=True)
        class Nowhere(WireObject):
            uav: int = wire_field(Integer(0, 1))
    with pytest.raises(ValueError, match="'<name>/<version>'"):
        wire_message("swarmsearch.unversioned", topic="team")
    assert message_types() == before


def test_a_constant_is_not_an_init_argument() -> None:
    init_names = [f.name for f in dataclasses.fields(TeamMessage) if f.init]
    assert "frame" not in init_names and "frame" in [f.name for f in dataclasses.fields(TeamMessage)]
    with pytest.raises(TypeError):
        RadarMessage(stamp_s=1.0, uav=0, frame="world")  # type: ignore[call-arg]
