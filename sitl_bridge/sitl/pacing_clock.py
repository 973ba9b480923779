"""The wall clock the server paces itself against, injectable for tests and benchmarks."""

from __future__ import annotations

import time
from typing import Protocol


class Clock(Protocol):
    """Monotonic seconds for pacing and Unix seconds for timestamps."""

    def monotonic(self) -> float: ...

    def unix(self) -> float: ...


class SystemClock:
    """The real clock: ``time.monotonic`` and ``time.time``."""

    def monotonic(self) -> float:
        return time.monotonic()

    def unix(self) -> float:
        return time.time()


class ManualClock:
    """A clock that moves only when told to (``advance``); for deterministic tests."""

    def __init__(self, start_unix_s: float = 1_700_000_000.0) -> None:
        self._mono = 0.0
        self._unix0 = start_unix_s

    def advance(self, seconds: float) -> None:
        self._mono += seconds

    def monotonic(self) -> float:
        return self._mono

    def unix(self) -> float:
        return self._unix0 + self._mono
