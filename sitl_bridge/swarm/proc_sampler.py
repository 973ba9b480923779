"""CPU and memory of a swarm's child processes, sampled from ``/proc`` while they run.

:class:`ProcessSampler` reads, every ``period_s`` wall seconds, each child's CPU time
(``/proc/<pid>/stat`` utime + stime, in clock ticks) and resident memory (``/proc/<pid>/status``
VmRSS). :meth:`ProcessSampler.figures` gives per child the CPU fraction (CPU seconds per wall
second, 1.0 = one core) over the second half of the sampled time, the steady state after
start-up, imports and take-off, and the largest RSS seen (MB). Off Linux (no ``/proc``) it
samples nothing and the figures are empty.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

from sitl_bridge.procfs import process_cpu_s, process_rss_mb


class ProcessSampler:
    """Samples the processes ``pids()`` names (name -> pid) on a daemon thread; a context manager."""

    def __init__(self, pids: Callable[[], dict[str, int]], period_s: float = 1.0) -> None:
        self._pids = pids
        self.period_s = period_s
        self.samples: dict[str, list[tuple[float, float, float]]] = {}  # name -> [(wall s, cpu s, rss MB)]
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="proc-sampler", daemon=True)

    def __enter__(self) -> ProcessSampler:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0 * self.period_s + 1.0)

    def sample_once(self) -> None:
        now = time.monotonic()
        for name, pid in self._pids().items():
            cpu, rss = process_cpu_s(pid), process_rss_mb(pid)
            if cpu is not None and rss is not None:
                self.samples.setdefault(name, []).append((now, cpu, rss))

    def _run(self) -> None:
        while not self._stop.is_set():
            self.sample_once()
            self._stop.wait(self.period_s)

    def figures(self) -> dict[str, dict[str, Any]]:
        """name -> {cpu_fraction (second half of its samples), rss_mb_max, sampled_s}."""
        out: dict[str, dict[str, Any]] = {}
        for name, rows in self.samples.items():
            if len(rows) < 3:
                continue
            first, last = rows[len(rows) // 2], rows[-1]
            span = last[0] - first[0]
            out[name] = {"cpu_fraction": (last[1] - first[1]) / span if span > 0 else None,
                         "rss_mb_max": max(r[2] for r in rows), "sampled_s": rows[-1][0] - rows[0][0]}
        return out
