"""Process memory from /proc (sitl_bridge/procfs.py): an agent's peak is its own, not its launcher's."""

from __future__ import annotations

import os
import sys

import pytest

from sitl_bridge.procfs import own_peak_rss_mb, process_cpu_s, process_rss_mb

pytestmark = pytest.mark.skipif(not os.path.exists("/proc/self/status"), reason="needs Linux /proc")

_CHILD = ("import resource; from sitl_bridge.procfs import own_peak_rss_mb; "
          "print(own_peak_rss_mb(), resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0)")


def test_a_forked_child_reports_its_own_peak_not_the_parents() -> None:
    """A launcher holding 300 MB forks and execs a child (as ``subprocess`` does with a new
    session): ``ru_maxrss`` carries the parent's 300 MB into the child, ``VmHWM`` does not."""
    ballast = bytearray(300 * 2 ** 20)
    ballast[:: 4096] = b"x" * len(ballast[:: 4096])  # touch every page: resident
    read_fd, write_fd = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: replace the image at once, as a launcher does
        os.close(read_fd)
        os.dup2(write_fd, 1)
        os.execv(sys.executable, [sys.executable, "-c", _CHILD])
    os.close(write_fd)
    with os.fdopen(read_fd) as out:
        own_mb, maxrss_mb = (float(v) for v in out.read().split())
    _, status = os.waitpid(pid, 0)
    assert os.waitstatus_to_exitcode(status) == 0
    assert maxrss_mb > 300.0  # the inherited figure the agents used to report
    assert own_mb < 150.0  # the interpreter and numpy: tens of MB
    del ballast


def test_the_figures_of_this_process() -> None:
    assert own_peak_rss_mb() >= (process_rss_mb(os.getpid()) or 0.0) > 0.0
    assert (process_cpu_s(os.getpid()) or 0.0) > 0.0
    assert process_rss_mb(2 ** 22 + 12345) is None and process_cpu_s(2 ** 22 + 12345) is None  # no such pid
