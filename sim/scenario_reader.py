"""Typed, range-checked reading of one TOML table for :mod:`sim.scenario`, whose errors name the
file and the dotted key."""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping, Sequence
from typing import Any


class ScenarioError(ValueError):
    """A scenario file is malformed; the message names the file and the key."""


class TableReader:
    """Pulls typed, range-checked values out of a TOML table and rejects leftovers."""

    def __init__(self, table: Mapping[str, Any], prefix: str, source: str) -> None:
        if not isinstance(table, Mapping):
            raise ScenarioError(f"{source}: '{prefix}' must be a table")
        self._table = dict(table)
        self._prefix = prefix
        self._source = source
        self._used: set[str] = set()

    @property
    def source(self) -> str:
        """The file (or other source) the table came from, for error messages."""
        return self._source

    def key(self, name: str) -> str:
        return f"{self._prefix}.{name}" if self._prefix else name

    def fail(self, name: str, why: str) -> ScenarioError:
        return ScenarioError(f"{self._source}: key '{self.key(name)}' {why}")

    def has(self, name: str) -> bool:
        return name in self._table

    def raw(self, name: str, default: Any = ...) -> Any:
        self._used.add(name)
        if name not in self._table:
            if default is not ...:
                return default
            typo = difflib.get_close_matches(name, [k for k in self._table if k not in self._used], n=1)
            if typo:
                raise self.fail(typo[0], f"is not a known key (did you mean '{name}'?)")
            raise self.fail(name, "is missing")
        return self._table[name]

    def number(self, name: str, default: Any = ..., lo: float | None = None,
               hi: float | None = None, lo_open: bool = False) -> float:
        value = self.raw(name, default)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise self.fail(name, f"must be a finite number, got {value!r}")
        if lo is not None and (value < lo or (lo_open and value <= lo)):
            raise self.fail(name, f"must be {'>' if lo_open else '>='} {lo}, got {value!r}")
        if hi is not None and value > hi:
            raise self.fail(name, f"must be <= {hi}, got {value!r}")
        return float(value)

    def integer(self, name: str, default: Any = ..., lo: int | None = None) -> int:
        value = self.raw(name, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(name, f"must be an integer, got {value!r}")
        if lo is not None and value < lo:
            raise self.fail(name, f"must be >= {lo}, got {value!r}")
        return int(value)

    def boolean(self, name: str, default: Any = ...) -> bool:
        value = self.raw(name, default)
        if not isinstance(value, bool):
            raise self.fail(name, f"must be true or false, got {value!r}")
        return value

    def string(self, name: str, default: Any = ..., choices: Sequence[str] | None = None) -> str:
        value = self.raw(name, default)
        if not isinstance(value, str):
            raise self.fail(name, f"must be a string, got {value!r}")
        if choices is not None and value not in choices:
            raise self.fail(name, f"must be one of {list(choices)}, got {value!r}")
        return value

    def vector(self, name: str, length: int, default: Any = ...) -> tuple[float, ...]:
        value = self.raw(name, default)
        if not isinstance(value, (list, tuple)) or len(value) != length:
            raise self.fail(name, f"must be a list of {length} numbers, got {value!r}")
        for item in value:
            if isinstance(item, bool) or not isinstance(item, (int, float)) or not math.isfinite(item):
                raise self.fail(name, f"must hold finite numbers, got {value!r}")
        return tuple(float(v) for v in value)

    def table(self, name: str) -> TableReader:
        return TableReader(self.raw(name), self.key(name), self._source)

    def table_list(self, name: str, default: Any = ...) -> list[TableReader]:
        value = self.raw(name, default)
        if not isinstance(value, list):
            raise self.fail(name, "must be an array of tables")
        return [TableReader(item, f"{self.key(name)}[{i}]", self._source) for i, item in enumerate(value)]

    def done(self) -> None:
        unknown = sorted(set(self._table) - self._used)
        if unknown:
            raise self.fail(unknown[0], "is not a known key" + (
                f" (also unknown: {', '.join(unknown[1:])})" if len(unknown) > 1 else ""))
