"""The kinds of field a wire message is declared with (:mod:`sitl_bridge.bus.schema`).

Each kind reads one present, non-null JSON value (``read``: range checked, converted to its
Python type), writes one (``write``) and says what it accepts (``describe``, for the message
reference). Errors come from :class:`sitl_bridge.bus.wire.Fields` (or name the field the same
way), so a refusal is a MessageError with the dotted path of the field. A range bound is a
number or the name of a :class:`MessageLimits` attribute, read from the receiver's limits.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from sitl_bridge.bus.visit_map import VisitMap, decode_bits
from sitl_bridge.bus.wire import Fields, MessageError, MessageLimits

if TYPE_CHECKING:
    from sitl_bridge.bus.schema import WireObject

#: A range bound: a number, or the name of a MessageLimits attribute read at decode time.
Bound = int | float | str
#: Largest visit count in one explored-cell entry.
MAX_CELL_COUNT = 2**31 - 1


def _resolve(bound: Bound, limits: MessageLimits) -> Any:
    return getattr(limits, bound) if isinstance(bound, str) else bound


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
        return f"number in {'(' if self.lo_open else '['}{self.lo!s}, {self.hi!s}]"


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
        return f"integer in [{self.lo!s}, {self.hi!s}]"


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
        return f"[3 numbers], each |v| <= {self.bound!s}"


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

    of: type[WireObject]
    max_len: Bound = "max_items"

    def read(self, f: Fields, name: str, limits: MessageLimits) -> tuple[Any, ...]:
        layout = self.of.__wire__  # set by @wire_struct (sitl_bridge.bus.schema)
        return f.items(name, _resolve(self.max_len, limits), lambda sub: layout.read(sub, limits))

    def write(self, value: Any) -> Any:
        layout = self.of.__wire__
        return [layout.write(item) for item in value]

    def describe(self) -> str:
        return f"[{self.of.__name__}, ...] (at most {self.max_len!s})"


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


@dataclass(frozen=True)
class ExploredMap:
    """A whole explored map, ``{"shape": [gx, gy, gz], "bits": "<base64>"}``
    (:mod:`sitl_bridge.bus.visit_map`), decoded to a :class:`VisitMap`. The shape is 3
    integers >= 1 of at most ``limits.max_map_cells`` cells, equal to ``limits.grid_shape``
    when given; ``bits`` must be exactly the grid's strict base64."""

    def read(self, f: Fields, name: str, limits: MessageLimits) -> VisitMap:
        obj = Fields(f.raw(name), f.name(name))
        shape_path = obj.name("shape")
        shape = obj.raw("shape")
        if (not isinstance(shape, list) or len(shape) != 3
                or any(isinstance(n, bool) or not isinstance(n, int) or n < 1 for n in shape)):
            raise MessageError("invalid", shape_path, f"must be [gx, gy, gz] integers >= 1, got {repr(shape)[:60]}")
        grid = (shape[0], shape[1], shape[2])
        if limits.grid_shape is not None and grid != tuple(limits.grid_shape):
            raise MessageError("invalid", shape_path, f"{shape} is not this swarm's visit grid "
                                                      f"{list(limits.grid_shape)}")
        if grid[0] * grid[1] * grid[2] > limits.max_map_cells:
            raise MessageError("invalid", shape_path, f"{shape} has more cells than the limit of "
                                                      f"{limits.max_map_cells}")
        bits = obj.raw("bits")
        if not isinstance(bits, str):
            raise MessageError("invalid", obj.name("bits"), f"must be a base64 string, got {type(bits).__name__}")
        try:
            raw = decode_bits(bits, grid)
        except ValueError as exc:
            raise MessageError("invalid", obj.name("bits"), str(exc)) from None
        obj.done()
        return VisitMap(grid, raw)

    def write(self, value: Any) -> Any:
        return value.to_wire()

    def describe(self) -> str:
        return '{"shape": [gx, gy, gz], "bits": base64 bitset} (at most max_map_cells cells)'


Kind = Number | Integer | Boolean | Choice | Constant | Vector3 | Identifier | Items | VisitCells | ExploredMap
