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


def interrupt_when_ready(argv: list[str], ready: Callable[[], object], what: str, *, cwd: str | None = None,
                         ready_timeout_s: float = 240.0, exit_timeout_s: float = 120.0) -> tuple[int, str, str]:
    """Start ``argv``, wait (``ready_timeout_s``) until ``ready()`` holds, send it SIGINT (Ctrl-C)
    and wait for it to exit: (return code, stdout, stderr). The process is killed if it is still
    running when this returns or raises."""
    import signal
    import subprocess

    proc = subprocess.Popen(argv, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_until(ready, ready_timeout_s, what)
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=exit_timeout_s)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    return proc.returncode, stdout, stderr
