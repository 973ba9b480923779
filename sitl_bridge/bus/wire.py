"""Strict JSON reading for the swarm bus: limits, errors and a field reader.

:mod:`sitl_bridge.bus.schema` builds the message types on top of this. Everything that can go
wrong with an incoming payload becomes a :class:`MessageError` whose ``reason`` is one of
:data:`DROP_REASONS` (what the bus counts drops by) and whose ``field`` names the offending
field as a dotted path (``detections[2].pos_ned_m``).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

#: Why a message was refused. ``invalid`` covers every field-level problem (missing, extra,
#: wrong type, NaN/inf, out of range); the others have their own counters.
DROP_REASONS = ("oversized", "decode", "schema", "invalid", "stale", "future", "spoofed",
                "bad_key", "own_echo", "overflow", "not_put")


class MessageError(ValueError):
    """An incoming message was refused.

    reason: one of :data:`DROP_REASONS`. field: dotted path of the offending field, or
    ``"payload"`` / ``"key"`` when the whole payload or the key is at fault.
    """

    def __init__(self, reason: str, field: str, detail: str) -> None:
        assert reason in DROP_REASONS, reason
        super().__init__(f"{field}: {detail}")
        self.reason = reason
        self.field = field
        self.detail = detail


@dataclass(frozen=True)
class MessageLimits:
    """Bounds an incoming message must respect. Distances in metres, times in seconds.

    max_bytes: largest accepted payload (checked before parsing).
    max_age_s / max_future_s: a message stamped more than this before / after the receiver's
    ``now_s`` is ``stale`` / ``future`` (only checked when a ``now_s`` is given).
    max_abs_pos_m: bound on each local NED coordinate. max_speed_m_s: bound on each velocity
    component. max_items: most detections / targets / vehicles / obstacles in one message.
    max_cells: most explored-cell entries in one team message. max_map_cells: most cells of a
    whole explored map (``explored_map``; it must fit ``max_bytes`` too: 2**18 cells are
    43,692 base64 characters). max_uav: UAV indices must be below this. grid_shape: if given,
    explored cells must lie inside it and an explored map must have exactly this shape.
    """

    max_bytes: int = 65536
    max_age_s: float = 2.0
    max_future_s: float = 0.5
    max_abs_pos_m: float = 1.0e5
    max_speed_m_s: float = 200.0
    max_sigma_m: float = 1.0e4
    max_items: int = 512
    max_cells: int = 4096
    max_map_cells: int = 2**18
    max_uav: int = 1024
    max_seq: int = 2**53
    max_id_len: int = 64
    grid_shape: tuple[int, int, int] | None = None

    def __post_init__(self) -> None:
        for name in ("max_bytes", "max_items", "max_cells", "max_map_cells", "max_uav", "max_seq", "max_id_len"):
            if getattr(self, name) < 1:
                raise ValueError(f"MessageLimits.{name} must be >= 1, got {getattr(self, name)!r}")
        for name in ("max_age_s", "max_future_s", "max_abs_pos_m", "max_speed_m_s", "max_sigma_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"MessageLimits.{name} must be a finite number >= 0, got {value!r}")

    @property
    def max_uav_index(self) -> int:
        """The largest accepted UAV index (``max_uav - 1``)."""
        return self.max_uav - 1


DEFAULT_LIMITS = MessageLimits()


def _reject_constant(name: str) -> float:
    raise ValueError(f"{name} is not allowed (numbers must be finite)")


def _finite_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise ValueError(f"number {text[:30]} is out of range (numbers must be finite)")
    return value


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise ValueError(f"duplicate field {key!r}")
        out[key] = value
    return out


def parse_json_object(payload: bytes | bytearray | memoryview | str, limits: MessageLimits) -> dict[str, Any]:
    """Size check, strict UTF-8 decode and JSON parse (no NaN/Infinity, no duplicate keys)."""
    raw = payload.encode("utf-8") if isinstance(payload, str) else bytes(payload)
    if len(raw) > limits.max_bytes:
        raise MessageError("oversized", "payload",
                           f"{len(raw)} bytes exceeds the limit of {limits.max_bytes}")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise MessageError("decode", "payload", f"not UTF-8 ({exc.reason} at byte {exc.start})") from None
    try:
        value = json.loads(text, parse_constant=_reject_constant, parse_float=_finite_float,
                           object_pairs_hook=_no_duplicates)
    except RecursionError:
        raise MessageError("decode", "payload", "JSON nested too deeply") from None
    except ValueError as exc:  # json.JSONDecodeError is a ValueError
        raise MessageError("decode", "payload", f"not valid JSON ({exc})") from None
    if not isinstance(value, dict):
        raise MessageError("decode", "payload", f"must be a JSON object, got {type(value).__name__}")
    return value


def _finite_number(value: Any) -> bool:
    """A JSON number that is finite (an int of any size is; bools are not numbers)."""
    if isinstance(value, bool):
        return False
    if isinstance(value, int):
        return True
    return isinstance(value, float) and math.isfinite(value)


class Fields:
    """Typed, range-checked reads from one JSON object; :meth:`done` rejects leftovers."""

    def __init__(self, obj: Any, path: str) -> None:
        if not isinstance(obj, Mapping):
            raise MessageError("invalid", path or "payload", f"must be an object, got {_kind(obj)}")
        self._obj = obj
        self._path = path
        self._used: set[str] = set()

    def name(self, field: str) -> str:
        return f"{self._path}.{field}" if self._path else field

    def fail(self, field: str, detail: str, reason: str = "invalid") -> MessageError:
        return MessageError(reason, self.name(field), detail)

    def raw(self, field: str, optional: bool = False) -> Any:
        """The raw value; an optional field may be absent or null (both give None)."""
        self._used.add(field)
        if field not in self._obj:
            if optional:
                return None
            raise self.fail(field, "is missing")
        value = self._obj[field]
        if value is None and not optional:
            raise self.fail(field, "must not be null")
        return value

    def number(self, field: str, lo: float, hi: float, optional: bool = False,
               lo_open: bool = False) -> float | None:
        value = self.raw(field, optional)
        if value is None:
            return None
        if not _finite_number(value):
            raise self.fail(field, f"must be a finite number, got {_show(value)}")
        if value < lo or value > hi or (lo_open and value <= lo):
            raise self.fail(field, f"must be in {'(' if lo_open else '['}{lo:g}, {hi:g}], got {value!r}")
        return float(value)

    def integer(self, field: str, lo: int, hi: int, optional: bool = False) -> int | None:
        value = self.raw(field, optional)
        if value is None:
            return None
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(field, f"must be an integer, got {_show(value)}")
        if value < lo or value > hi:
            raise self.fail(field, f"must be in [{lo}, {hi}], got {value!r}")
        return int(value)

    def boolean(self, field: str) -> bool:
        value = self.raw(field)
        if not isinstance(value, bool):
            raise self.fail(field, f"must be true or false, got {_show(value)}")
        return value

    def choice(self, field: str, choices: tuple[str, ...]) -> str:
        value = self.raw(field)
        if not isinstance(value, str) or value not in choices:
            raise self.fail(field, f"must be one of {list(choices)}, got {_show(value)}")
        return value

    def vector(self, field: str, bound: float, optional: bool = False) -> tuple[float, float, float] | None:
        """A list of exactly 3 finite numbers, each within [-bound, bound]."""
        value = self.raw(field, optional)
        if value is None:
            return None
        if not isinstance(value, list) or len(value) != 3:
            raise self.fail(field, f"must be a list of 3 numbers, got {_show(value)}")
        for i, item in enumerate(value):
            if not _finite_number(item):
                raise self.fail(f"{field}[{i}]", f"must be a finite number, got {_show(item)}")
            if abs(item) > bound:
                raise self.fail(f"{field}[{i}]", f"magnitude must be <= {bound:g}, got {item!r}")
        return (float(value[0]), float(value[1]), float(value[2]))

    def items(self, field: str, max_len: int, read: Callable[[Fields], Any]) -> tuple[Any, ...]:
        """A list of objects, each read by ``read(Fields)`` (which must call ``done``)."""
        value = self.raw(field)
        if not isinstance(value, list):
            raise self.fail(field, f"must be a list, got {_kind(value)}")
        if len(value) > max_len:
            raise self.fail(field, f"holds {len(value)} entries, more than the limit of {max_len}")
        return tuple(read(Fields(item, f"{self.name(field)}[{i}]")) for i, item in enumerate(value))

    def done(self) -> None:
        extra = sorted(set(self._obj) - self._used)
        if extra:
            raise self.fail(extra[0], "is not a known field" + (
                f" (also unknown: {', '.join(extra[1:])})" if len(extra) > 1 else ""))


def _kind(value: Any) -> str:
    return "null" if value is None else type(value).__name__


def _show(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def dumps(obj: Mapping[str, Any]) -> bytes:
    """Compact UTF-8 JSON; NaN/inf raise MessageError (reason ``invalid``)."""
    try:
        return json.dumps(obj, separators=(",", ":"), allow_nan=False, ensure_ascii=False).encode("utf-8")
    except ValueError as exc:
        raise MessageError("invalid", "payload", f"cannot encode: {exc}") from None
