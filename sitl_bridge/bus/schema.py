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

Ranges are numbers or the names of :class:`MessageLimits` attributes (``"max_abs_pos_m"``),
so receivers tighten them per scenario without touching a declaration.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar, TypeVar

from sitl_bridge.bus.topics import SwarmKeyError, Topic, parse_swarm_key, parse_uav_key, topic
from sitl_bridge.bus.wire import DEFAULT_LIMITS, Fields, MessageError, MessageLimits, dumps, parse_json_object

#: A range bound: a number, or the name of a MessageLimits attribute read at decode time.
Bound = int | float | str
#: Message fields read right after the schema, in this order, when a message has them.
HEADER_FIELDS = ("frame", "stamp_s")
#: Largest visit count in one explored-cell entry.
MAX_CELL_COUNT = 2**31 - 1

T = TypeVar("T")
W = TypeVar("W", bound="WireObject")


def _resolve(bound: Bound, limits: MessageLimits) -> Any:
    return getattr(limits, bound) if isinstance(bound, str) else bound


def _show_bound(bound: Bound) -> str:
    return str(bound)


# ----------------------------------------------------------------------------- field kinds
# Each kind reads one present, non-null value (``read``), writes one (``write``) and says
# what it accepts (``describe``). Errors come from :class:`Fields`, so every kind names the
# field the same way.


@dataclass(frozen=True)
class Number:
    """A finite JSON number in [lo, hi] (``(lo, hi]`` with lo_open), decoded to float."""

    lo: Bound
    hi: Bound
    lo_open: bool = False

    def read(self, f: Fields, name: str, limits: MessageLimits) -> float:
        return f.number(name, _resolve(self.lo, limits), _resolve(self.hi, limits),  # type: ignore[return-value]
                        lo_open=self.lo_open)

    def write(self, value: Any) -> Any:
        return value

    def describe(self) -> str:
        return f"number in {'(' if self.lo_open else '['}{_show_bound(self.lo)}, {_show_bound(self.hi)}]"


@dataclass(frozen=True)
class Integer:
    """A JSON integer (not a bool, not 2.0) in [lo, hi]."""

    lo: Bound
    hi: Bound

    def read(self, f: Fields, name: str, limits: MessageLimits) -> int:
        return f.integer(name, _resolve(self.lo, limits), _resolve(self.hi, limits))  # type: ignore[return-value]

    def write(self, value: Any) -> Any:
        return value

    def describe(self) -> str:
        return f"integer in [{_show_bound(self.lo)}, {_show_bound(self.hi)}]"


@dataclass(frozen=True)
class Boolean:
    """JSON true or false."""

    def read(self, f: Fields, name: str, limits: MessageLimits) -> bool:
        return f.boolean(name)

    def write(self, value: Any) -> Any:
        return value

    def describe(self) -> str:
        return "true | false"


@dataclass(frozen=True)
class Choice:
    """One of a fixed set of strings."""

    choices: tuple[str, ...]

    def read(self, f: Fields, name: str, limits: MessageLimits) -> str:
        return f.choice(name, self.choices)

    def write(self, value: Any) -> Any:
        return value

    def describe(self) -> str:
        return " | ".join(self.choices)


@dataclass(frozen=True)
class Constant:
    """A string every message carries unchanged (declare with ``init=False``)."""

    value: str

    def read(self, f: Fields, name: str, limits: MessageLimits) -> str:
        return f.choice(name, (self.value,))

    def write(self, value: Any) -> Any:
        return self.value

    def describe(self) -> str:
        return f"always {self.value!r}"


@dataclass(frozen=True)
class Vector3:
    """A list of exactly 3 finite numbers, each within [-bound, bound]; decoded to a tuple."""

    bound: Bound

    def read(self, f: Fields, name: str, limits: MessageLimits) -> tuple[float, float, float]:
        return f.vector(name, _resolve(self.bound, limits))  # type: ignore[return-value]

    def write(self, value: Any) -> Any:
        return list(value)

    def describe(self) -> str:
        return f"[3 numbers], each |v| <= {_show_bound(self.bound)}"


@dataclass(frozen=True)
class Identifier:
    """A sensor's or finder's own id: an integer (|id| <= ``max_seq``) or a string of 1 to
    ``max_id_len`` characters. Declare it optional: null means none."""

    def read(self, f: Fields, name: str, limits: MessageLimits) -> int | str:
        value = f.raw(name, optional=True)
        if isinstance(value, bool) or not isinstance(value, (int, str)):
            raise f.fail(name, f"must be an integer, a string or null, got {type(value).__name__}")
        if isinstance(value, int) and abs(value) > limits.max_seq:
            raise f.fail(name, f"magnitude must be <= {limits.max_seq}")
        if isinstance(value, str) and not 0 < len(value) <= limits.max_id_len:
            raise f.fail(name, f"must be 1-{limits.max_id_len} characters long")
        return value

    def write(self, value: Any) -> Any:
        return value

    def describe(self) -> str:
        return "integer | string (max_seq, max_id_len)"


@dataclass(frozen=True)
class Items:
    """A list of at most ``max_len`` objects, each a :func:`wire_struct` ``of``; a tuple."""

    of: type
    max_len: Bound = "max_items"

    def read(self, f: Fields, name: str, limits: MessageLimits) -> tuple[Any, ...]:
        layout = layout_of(self.of)
        return f.items(name, _resolve(self.max_len, limits), lambda sub: layout.read(sub, limits))

    def write(self, value: Any) -> Any:
        layout = layout_of(self.of)
        return [layout.write(item) for item in value]

    def describe(self) -> str:
        return f"[{self.of.__name__}, ...] (at most {_show_bound(self.max_len)})"


@dataclass(frozen=True)
class VisitCells:
    """Explored cells: a list of at most ``max_cells`` ``[ix, iy, iz, count]`` integer lists,
    indices >= 0 (inside ``limits.grid_shape`` when given), count in [1, 2**31 - 1]."""

    def read(self, f: Fields, name: str, limits: MessageLimits) -> tuple[tuple[int, int, int, int], ...]:
        value = f.raw(name)
        path = f.name(name)
        if not isinstance(value, list):
            raise MessageError("invalid", path, f"must be a list, got {type(value).__name__}")
        if len(value) > limits.max_cells:
            raise MessageError("invalid", path, f"holds {len(value)} entries, more than the limit of "
                                                f"{limits.max_cells}")
        return tuple(self._cell(f"{path}[{i}]", entry, limits.grid_shape) for i, entry in enumerate(value))

    @staticmethod
    def _cell(path: str, entry: Any, grid: tuple[int, int, int] | None) -> tuple[int, int, int, int]:
        if (not isinstance(entry, list) or len(entry) != 4
                or any(isinstance(v, bool) or not isinstance(v, int) for v in entry)):
            raise MessageError("invalid", path, f"must be [ix, iy, iz, count] ints, got {repr(entry)[:60]}")
        ix, iy, iz, count = entry
        if not 1 <= count <= MAX_CELL_COUNT:
            raise MessageError("invalid", path, f"count must be in [1, {MAX_CELL_COUNT}], got {count}")
        if min(ix, iy, iz) < 0 or (grid is not None and not (ix < grid[0] and iy < grid[1] and iz < grid[2])):
            raise MessageError("invalid", path, f"cell {(ix, iy, iz)} lies outside the grid "
                                                f"{grid if grid is not None else '(>= 0)'}")
        return (ix, iy, iz, count)

    def write(self, value: Any) -> Any:
        return [list(cell) for cell in value]

    def describe(self) -> str:
        return "[[ix, iy, iz, count], ...] (at most max_cells)"


Kind = Number | Integer | Boolean | Choice | Constant | Vector3 | Identifier | Items | VisitCells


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
    return msg  # type: ignore[no-any-return]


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
