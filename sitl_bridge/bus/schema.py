"""Wire messages declared once, as data: encode, strict decode and validation come from it.

A message is a frozen dataclass whose every field carries its wire declaration
(:func:`wire_field`: a field kind with its range, the unit, whether it is optional); the
class decorator :func:`wire_message` adds its schema string (``"<name>/<version>"``) and its
topic in the table (:mod:`sitl_bridge.bus.topics`); :func:`wire_struct` declares a nested
object (a list entry). From that one declaration:

- ``msg.to_json()`` / :func:`encode`: the JSON object in declaration order, ``"schema"``
  first; values are written as given (a Python int stays a JSON integer); an optional field
  that is None is left out or written as null, as its declaration says.
- :func:`decode_message`: size limit, strict UTF-8 JSON (no NaN/inf, no duplicate keys), the
  schema and version first, then the header (``frame``, ``stamp_s``), then every field in
  declaration order with its type and range, then unknown keys, then the key the sample came
  on (a UAV-keyed topic's ``uav`` field must equal the key's index: else ``spoofed``), then
  freshness against ``now_s``. Every refusal is a :class:`MessageError` naming the field as a
  dotted path (``detections[2].pos_ned_m[1]``) with one of the reasons the bus counts.

The field kinds (:class:`Number`, :class:`Vector3`, :class:`Items`, :class:`ExploredMap` (a
whole explored map as a base64 bitset, :mod:`sitl_bridge.bus.visit_map`), ...) live in
:mod:`sitl_bridge.bus.field_kinds` and are re-exported here. Ranges are numbers or the names
of :class:`MessageLimits` attributes (``"max_abs_pos_m"``), so receivers tighten them per
scenario without touching a declaration.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar, TypeVar

from sitl_bridge.bus.field_kinds import (
    Boolean,
    Bound,
    Choice,
    Constant,
    ExploredMap,
    Identifier,
    Integer,
    Items,
    Kind,
    Number,
    Vector3,
    VisitCells,
)
from sitl_bridge.bus.topics import SwarmKeyError, Topic, parse_swarm_key, parse_uav_key, topic
from sitl_bridge.bus.wire import DEFAULT_LIMITS, Fields, MessageError, MessageLimits, dumps, parse_json_object

#: Message fields read right after the schema, in this order, when a message has them.
HEADER_FIELDS = ("frame", "stamp_s")

T = TypeVar("T")
W = TypeVar("W", bound="WireObject")

__all__ = [
    "HEADER_FIELDS", "Boolean", "Bound", "Choice", "Constant", "ExploredMap", "Identifier", "Integer", "Items", "Kind",
    "Number", "Vector3", "VisitCells", "WireField", "WireLayout", "WireObject", "WireSpec", "decode_message",
    "encode", "field_table", "layout_of", "message_for_topic", "message_types", "wire_field", "wire_message",
    "wire_struct",
]


# ----------------------------------------------------------------------------- declarations


@dataclass(frozen=True)
class WireSpec:
    """The wire declaration of one field (kept in the dataclass field's metadata).

    kind: what the value is and its range. unit: SI unit of the value (``"m"``, ``"m/s"``,
    ``"s"``) or None. optional: the field may be absent or null (None in Python).
    none_as_null: an optional field that is None is written as null (else left out).
    doc: one line for the message reference.
    """

    kind: Kind
    unit: str | None = None
    optional: bool = False
    none_as_null: bool = False
    doc: str = ""


_META = "swarmsearch.wire"


def wire_field(kind: Kind, *, unit: str | None = None, optional: bool = False, none_as_null: bool = False,
               doc: str = "", default: Any = dataclasses.MISSING, init: bool = True) -> Any:
    """A dataclass field with its wire declaration. An optional field defaults to None; a
    :class:`Constant` is not an ``__init__`` argument (``init=False``, its value the default)."""
    if isinstance(kind, Constant):
        default, init = kind.value, False
    elif optional and default is dataclasses.MISSING:
        default = None
    spec = WireSpec(kind=kind, unit=unit, optional=optional, none_as_null=none_as_null, doc=doc)
    return dataclasses.field(default=default, init=init, metadata={_META: spec})


@dataclass(frozen=True)
class WireField:
    """One declared field: its name, declaration and whether ``__init__`` takes it."""

    name: str
    spec: WireSpec
    init: bool

    def read(self, f: Fields, limits: MessageLimits) -> Any:
        if self.spec.optional and f.raw(self.name, optional=True) is None:
            return None
        return self.spec.kind.read(f, self.name, limits)

    def write(self, value: Any, out: dict[str, Any]) -> None:
        if value is None and self.spec.optional:
            if self.spec.none_as_null:
                out[self.name] = None
            return
        out[self.name] = self.spec.kind.write(value)


@dataclass(frozen=True)
class WireLayout:
    """What :func:`wire_struct` / :func:`wire_message` derive from a class: its fields in
    wire order, and for a message its schema string and topic."""

    cls: type
    fields: tuple[WireField, ...]
    schema: str | None = None
    topic_name: str | None = None

    @property
    def topic(self) -> Topic:
        assert self.topic_name is not None, f"{self.cls.__name__} is a struct, not a message"
        return topic(self.topic_name)

    def decode_order(self) -> tuple[WireField, ...]:
        if self.schema is None:
            return self.fields
        header = [f for name in HEADER_FIELDS for f in self.fields if f.name == name]
        return (*header, *(f for f in self.fields if f.name not in HEADER_FIELDS))

    def write(self, obj: Any) -> dict[str, Any]:
        out: dict[str, Any] = {} if self.schema is None else {"schema": self.schema}
        for fld in self.fields:
            fld.write(getattr(obj, fld.name), out)
        return out

    def read(self, f: Fields, limits: MessageLimits) -> Any:
        """Every field, then unknown keys refused; the schema is checked before this."""
        values = {fld.name: fld.read(f, limits) for fld in self.decode_order()}
        f.done()
        return self.cls(**{fld.name: values[fld.name] for fld in self.fields if fld.init})


_MESSAGES: dict[str, WireLayout] = {}


def _layout(cls: type, schema: str | None, topic_name: str | None) -> WireLayout:
    if not (dataclasses.is_dataclass(cls) and issubclass(cls, WireObject)):
        raise TypeError(f"{cls.__name__}: declare it a frozen @dataclass subclass of WireObject "
                        "under the wire decorator")
    fields = []
    for fld in dataclasses.fields(cls):
        spec = fld.metadata.get(_META)
        if not isinstance(spec, WireSpec):
            raise TypeError(f"{cls.__name__}.{fld.name} has no wire declaration (use wire_field)")
        if isinstance(spec.kind, Items):
            layout_of(spec.kind.of)  # a list's entries must be declared (before) with @wire_struct
        fields.append(WireField(fld.name, spec, fld.init))
    return WireLayout(cls, tuple(fields), schema, topic_name)


class WireObject:
    """Base of every declared struct and message: gives ``to_json``."""

    __wire__: ClassVar[WireLayout]

    def to_json(self) -> dict[str, Any]:
        """This object as the JSON object it travels as (see :mod:`sitl_bridge.bus.schema`)."""
        return layout_of(type(self)).write(self)


def wire_struct(cls: type[W]) -> type[W]:
    """Declare a nested wire object (an entry of an :class:`Items` list)."""
    cls.__wire__ = _layout(cls, None, None)
    return cls


def wire_message(schema: str, *, topic: str) -> Callable[[type[W]], type[W]]:
    """Declare a top-level message: ``schema`` is ``"<name>/<version>"``, ``topic`` its row in
    :data:`sitl_bridge.bus.topics.TOPICS` (a ``put`` topic); registers it for
    :func:`message_for_topic`."""
    name, _, version = schema.partition("/")
    if not name or not version:
        raise ValueError(f"schema {schema!r} must be '<name>/<version>'")

    def declare(cls: type[W]) -> type[W]:
        layout = _layout(cls, schema, topic)
        row = layout.topic
        if row.kind != "put":
            raise ValueError(f"{cls.__name__}: topic {topic!r} carries a {row.kind}, not messages")
        if row.per_uav and "uav" not in {f.name for f in layout.fields}:
            raise ValueError(f"{cls.__name__}: topic {topic!r} is per UAV, so the message needs a 'uav' field")
        if schema in _MESSAGES:
            raise ValueError(f"schema {schema!r} is declared twice ({_MESSAGES[schema].cls.__name__})")
        _MESSAGES[schema] = layout
        cls.__wire__ = layout
        return cls
    return declare


def layout_of(cls: type) -> WireLayout:
    """The wire layout of a declared struct or message class."""
    layout = getattr(cls, "__wire__", None)
    if not isinstance(layout, WireLayout) or layout.cls is not cls:
        raise TypeError(f"{cls.__name__} is not declared with wire_struct / wire_message")
    return layout


def message_types() -> tuple[type, ...]:
    """Every declared message class, in declaration order."""
    return tuple(layout.cls for layout in _MESSAGES.values())


def message_for_topic(name: str) -> type:
    """The message class that travels on topic ``name``; KeyError if none is declared."""
    for layout in _MESSAGES.values():
        if layout.topic_name == name:
            return layout.cls
    raise KeyError(f"no message is declared for topic {name!r}")


# ----------------------------------------------------------------------------- decode / encode


def _check_schema(f: Fields, expected: str) -> None:
    value = f.raw("schema", optional=True)
    if not isinstance(value, str):
        raise MessageError("schema", "schema", f"must be a string like {expected!r}, got {value!r}")
    name, _, version = value.partition("/")
    want_name, _, want_version = expected.partition("/")
    if name != want_name:
        raise MessageError("schema", "schema", f"expected {expected!r}, got {value[:60]!r}")
    if version != want_version:
        raise MessageError("schema", "schema", f"version {version[:20]!r} of {name} is not supported "
                                               f"(this build reads {want_version})")


def _check_key(key: str, row: Topic, msg: Any) -> None:
    if row.per_uav:
        try:
            _, key_uav, key_topic = parse_uav_key(key)
        except SwarmKeyError as exc:
            raise MessageError("bad_key", "key", str(exc)) from None
        if key_topic != row.name:
            raise MessageError("bad_key", "key", f"a {row.name} message arrived on {key!r}")
        if key_uav != msg.uav:
            raise MessageError("spoofed", "uav", f"claims uav {msg.uav} but arrived on {key!r}")
        return
    try:
        _, key_topic = parse_swarm_key(key)
    except SwarmKeyError as exc:
        raise MessageError("bad_key", "key", str(exc)) from None
    if key_topic != row.name:
        raise MessageError("bad_key", "key", f"a {row.name} message arrived on {key!r}")


def _check_freshness(stamp_s: float, now_s: float | None, limits: MessageLimits) -> None:
    if now_s is None:
        return
    age_s = now_s - stamp_s
    if age_s > limits.max_age_s:
        raise MessageError("stale", "stamp_s", f"{age_s:.3f} s old, more than {limits.max_age_s:g} s")
    if -age_s > limits.max_future_s:
        raise MessageError("future", "stamp_s", f"{-age_s:.3f} s in the future, more than "
                                                f"{limits.max_future_s:g} s")


def decode_message(cls: type[T], payload: bytes | bytearray | memoryview | str, *, now_s: float | None = None,
                   key: str | None = None, limits: MessageLimits = DEFAULT_LIMITS) -> T:
    """Parse and validate a payload of message ``cls`` (see the module docstring).

    now_s: the receiver's clock on the messages' time base; None skips the freshness check.
    key: the key the sample arrived on; if given, it must be a key of the message's topic
    (and of the same UAV for a per-UAV topic). Raises MessageError.
    """
    layout = layout_of(cls)
    assert layout.schema is not None, f"{cls.__name__} is a struct, not a message"
    f = Fields(parse_json_object(payload, limits), "")
    _check_schema(f, layout.schema)
    msg = layout.read(f, limits)
    if key is not None:
        _check_key(key, layout.topic, msg)
    if hasattr(msg, "stamp_s"):
        _check_freshness(msg.stamp_s, now_s, limits)
    return msg


def encode(msg: Any, limits: MessageLimits = DEFAULT_LIMITS) -> bytes:
    """UTF-8 JSON bytes of a declared message, checked by the same decoder receivers use (so
    a sender learns of an invalid or oversized message at once: MessageError)."""
    payload = dumps(layout_of(type(msg)).write(msg))
    decode_message(type(msg), payload, limits=limits)
    return payload


def field_table(cls: type) -> list[dict[str, Any]]:
    """The declaration of ``cls`` as rows (name, type, unit, optional, doc) for references."""
    return [{"name": fld.name, "type": fld.spec.kind.describe(), "unit": fld.spec.unit,
             "optional": fld.spec.optional, "doc": fld.spec.doc} for fld in layout_of(cls).fields]
