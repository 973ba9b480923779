"""CPU and memory of a process from Linux's ``/proc`` (``stat``, ``status``); None where unreadable.

Peak memory: ``VmHWM`` (the high-water mark of the process's own address space), not
``getrusage``'s ``ru_maxrss``. Linux folds the forking parent's memory into a child's
``ru_maxrss``: a fork copies the parent's address space and its high-water mark, and ``exec``
keeps the larger of that and the new image's peak (``signal->maxrss``). A swarm's agents,
started by a launcher that held 447 MB after 20 gap missions, all reported a 447 MB peak of
their own while each held about 100 MB (the gap benchmark of 2026-12-18); ``VmHWM`` starts
afresh at ``exec``.
"""

from __future__ import annotations

import os
import resource
import sys
from pathlib import Path

_TICKS_PER_S = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100


def process_cpu_s(pid: int) -> float | None:
    """CPU seconds (user + system) of process ``pid`` so far; None when it is gone."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = stat[stat.rindex(")") + 2:].split()  # after "pid (comm) ": state is field 3
    return (int(fields[11]) + int(fields[12])) / _TICKS_PER_S


def _status_mb(pid: int | str, field: str) -> float | None:
    """The ``field`` line (kB) of ``/proc/<pid>/status`` in MB; None when it cannot be read."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith(field + ":"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def process_rss_mb(pid: int) -> float | None:
    """Resident memory of ``pid`` in MB now (VmRSS); None when it is gone."""
    return _status_mb(pid, "VmRSS")


def own_peak_rss_mb() -> float:
    """This process's peak resident memory in MB since it started (``VmHWM``, module
    docstring); off Linux ``ru_maxrss`` (kB on Linux and BSD, bytes on macOS)."""
    peak = _status_mb("self", "VmHWM")
    if peak is not None:
        return peak
    maxrss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return maxrss / 2.0 ** 20 if sys.platform == "darwin" else maxrss / 1024.0
