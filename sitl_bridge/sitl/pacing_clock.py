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
