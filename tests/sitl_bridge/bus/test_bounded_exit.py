"""exit_within: a process stuck on its way out exits with every thread's stack on stderr; one
that gets out in time is untouched."""

from __future__ import annotations

import subprocess
import sys
import time

from tests.harness.swarm_harness import REPO

STUCK = """
import threading, time
from sitl_bridge.bus.bounded_exit import exit_within
lock = threading.Lock()
lock.acquire()
with exit_within(1.0):
    lock.acquire()  # never released: a close that waits forever
print("not reached")
"""

IN_TIME = """
import time
from sitl_bridge.bus.bounded_exit import exit_within
with exit_within(5.0):
    time.sleep(0.1)
time.sleep(6.0)  # past the deadline, after the block: disarmed
print("left in time")
"""


def _run(code: str) -> tuple[subprocess.CompletedProcess, float]:
    start = time.monotonic()
    proc = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=60,
                          check=False)
    return proc, time.monotonic() - start


def test_a_process_stuck_on_its_way_out_exits_and_says_where() -> None:
    proc, wall_s = _run(STUCK)
    assert proc.returncode == 1 and "not reached" not in proc.stdout
    assert "Timeout" in proc.stderr and 'File "<string>", line 7' in proc.stderr  # the stuck line
    assert wall_s < 30.0


def test_a_process_out_in_time_is_untouched() -> None:
    proc, _ = _run(IN_TIME)
    assert proc.returncode == 0 and "left in time" in proc.stdout and "Timeout" not in proc.stderr
