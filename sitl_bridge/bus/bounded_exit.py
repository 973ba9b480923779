"""A process that must not hang while it leaves the bus: a deadline on the way out.

Closing a zenoh session (undeclaring its subscribers, then the session) waits for the
subscriber callbacks that are running (zenoh 1.8 and later). Twice in the test suite under
load, ``swarmsearch view --record`` stayed alive for more than 30 s after its SIGINT, silent,
after the mission it recorded had ended (``tests/sitl_bridge/bus/test_router_netns.py``,
``tests/sitl_bridge/faults/test_partition.py``). :func:`exit_within` arms
:func:`faulthandler.dump_traceback_later` for the way out: if the process is still closing after
the deadline, the interpreter's C watchdog thread (it needs no GIL) prints every thread's stack
to stderr, so the hang says where it is, and exits with status 1. What the process wrote
before (a recorder's line-buffered file) is kept.

For command-line processes only: the watchdog is process-wide (one at a time).
"""

from __future__ import annotations

import contextlib
import faulthandler
import sys
from collections.abc import Iterator

#: Wall seconds a command may take to leave the bus after its work is done.
CLOSE_DEADLINE_S = 10.0


@contextlib.contextmanager
def exit_within(seconds: float = CLOSE_DEADLINE_S) -> Iterator[None]:
    """Within the block (the way out: closing sessions and files), the process exits with
    status 1 and every thread's stack on stderr if ``seconds`` pass; leaving the block disarms it."""
    faulthandler.dump_traceback_later(seconds, exit=True, file=sys.stderr)
    try:
        yield
    finally:
        faulthandler.cancel_dump_traceback_later()
