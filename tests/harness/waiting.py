"""The one way tests wait: poll a condition until it holds or a deadline passes.

Tests wait on conditions with deadlines, never on fixed sleeps before exact counts; when the
deadline passes the AssertionError says what was awaited, so a failure reads as a sentence.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TypeVar

T = TypeVar("T")


def wait_until(predicate: Callable[[], T], timeout_s: float = 10.0, what: str | Callable[[], str] = "the condition",
               interval_s: float = 0.05) -> T:
    """Call ``predicate`` every ``interval_s`` seconds until it returns something truthy, and
    return that; it is called once more at the deadline, so a slow predicate still gets its
    last look. After ``timeout_s`` seconds: AssertionError "timed out after T s waiting for
    WHAT" (``what`` may be a callable, evaluated only then, to describe the state it saw)."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() >= deadline:
            text = what() if callable(what) else what
            raise AssertionError(f"timed out after {timeout_s:g} s waiting for {text}")
        time.sleep(interval_s)
