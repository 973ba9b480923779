"""How the swarm bus treats one agent over time: team-message latency and gaps per peer.

Every team message carries ``stamp_s``, the swarm clock when its sender built it; the bus
stamps each arrival with the receiver's swarm clock (:meth:`SwarmBus.poll_team`'s ``heard``).
Both clocks are ``epoch + (now - epoch) * speed`` over the same host clock (or NTP/PTP
disciplined ones), so ``heard - stamp_s`` is the publish-to-receive latency in swarm seconds,
and divided by the speed in wall seconds. :class:`BusTiming` keeps those latencies (bounded:
the last ``max_samples``), the largest gap between two messages of any one peer, and per
time window (``window_s`` of swarm time) the latency percentiles, for a soak's report.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class _Window:
    start_s: float
    latencies_s: list[float] = field(default_factory=list)


class BusTiming:
    """Team-message latency and per-peer gaps (swarm seconds); see the module docstring.

    late_s: a message older than this on arrival counts as late (swarm seconds).
    """

    def __init__(self, *, late_s: float = 0.5, window_s: float = 60.0, max_samples: int = 20000,
                 max_windows: int = 240) -> None:
        self.late_s = late_s
        self.window_s = window_s
        self._latencies_s: deque[float] = deque(maxlen=max_samples)
        self._last_heard_s: dict[int, float] = {}
        self.max_gap_s = 0.0
        self.max_gap_uav: int | None = None
        self.received = 0
        self.late = 0
        self._windows: deque[dict[str, Any]] = deque(maxlen=max_windows)
        self._window: _Window | None = None

    def record(self, uav: int, stamp_s: float, heard_s: float) -> None:
        """A team message of peer ``uav`` stamped ``stamp_s`` heard at ``heard_s`` (swarm s)."""
        latency = heard_s - stamp_s
        self._latencies_s.append(latency)
        self.received += 1
        self.late += latency > self.late_s
        last = self._last_heard_s.get(uav)
        if last is not None and heard_s - last > self.max_gap_s:
            self.max_gap_s, self.max_gap_uav = heard_s - last, uav
        self._last_heard_s[uav] = heard_s
        if self._window is None or heard_s - self._window.start_s >= self.window_s:
            self._close_window()
            self._window = _Window(heard_s)
        self._window.latencies_s.append(latency)

    def forget(self, uav: int) -> None:
        """Peer ``uav`` left (its liveliness token went away): its silence is not a gap."""
        self._last_heard_s.pop(uav, None)

    def _close_window(self) -> None:
        if self._window is not None and self._window.latencies_s:
            lat = np.asarray(self._window.latencies_s) * 1e3
            self._windows.append({"start_s": self._window.start_s, "messages": int(lat.size),
                                  "latency_ms_p50": float(np.percentile(lat, 50)),
                                  "latency_ms_p99": float(np.percentile(lat, 99)),
                                  "latency_ms_max": float(lat.max())})

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready figures: latency p50/p99/max (ms, swarm time), messages, late, largest
        gap (ms) and whose, and the per-window percentiles so far."""
        lat = np.asarray(self._latencies_s) * 1e3
        windows = list(self._windows)
        if self._window is not None and self._window.latencies_s:
            cur = np.asarray(self._window.latencies_s) * 1e3
            windows.append({"start_s": self._window.start_s, "messages": int(cur.size),
                            "latency_ms_p50": float(np.percentile(cur, 50)),
                            "latency_ms_p99": float(np.percentile(cur, 99)), "latency_ms_max": float(cur.max())})
        return {"team_received": self.received, "team_late": self.late,
                "latency_ms_p50": float(np.percentile(lat, 50)) if lat.size else None,
                "latency_ms_p99": float(np.percentile(lat, 99)) if lat.size else None,
                "latency_ms_max": float(lat.max()) if lat.size else None,
                "max_gap_ms": self.max_gap_s * 1e3, "max_gap_uav": self.max_gap_uav, "windows": windows}
