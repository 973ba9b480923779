"""Thread-safe latest telemetry and HEARTBEAT-based link monitoring, shared by both backends.

Backends call :meth:`TelemetryStore.update` from their receive threads (MAVSDK's callback
thread, the pymavlink reader thread); the agent reads :meth:`TelemetryStore.snapshot` and
waits on conditions with :meth:`TelemetryStore.wait_for`, which wakes on every update.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from sitl_bridge.links.base import HEARTBEAT_TIMEOUT_S, Clock, LinkCallback, LinkError, VehicleTelemetry

log = logging.getLogger(__name__)

_FIELDS = frozenset(f.name for f in dataclasses.fields(VehicleTelemetry)) - {"link_alive"}


class TelemetryStore:
    """The latest value of every :class:`VehicleTelemetry` field, under one lock."""

    def __init__(self, clock: Clock = time.monotonic) -> None:
        self._clock = clock
        self._cond = threading.Condition()
        self._values: dict[str, Any] = {}
        self._closed = False

    @property
    def clock(self) -> Clock:
        return self._clock

    def update(self, *, heartbeat: bool = False, **values: Any) -> None:
        """Store new values (field names of :class:`VehicleTelemetry`) and wake waiters.

        ``heartbeat`` marks the update as a HEARTBEAT for link monitoring.
        """
        unknown = set(values) - _FIELDS
        if unknown:
            raise KeyError(f"unknown telemetry fields: {sorted(unknown)}")
        now = self._clock()
        with self._cond:
            for name in ("position_ned_m", "velocity_ned_m_s"):
                if name in values:
                    values[name] = np.array(values[name], dtype=float).reshape(3)
            self._values.update(values)
            self._values["last_update_s"] = now
            if heartbeat:
                self._values["last_heartbeat_s"] = now
            self._cond.notify_all()

    def snapshot(self) -> VehicleTelemetry:
        """A consistent copy of the latest values, with ``link_alive`` evaluated now."""
        with self._cond:
            values = dict(self._values)
        for name in ("position_ned_m", "velocity_ned_m_s"):
            if name in values:
                values[name] = values[name].copy()
        last = values.get("last_heartbeat_s", -math.inf)
        values["link_alive"] = (self._clock() - last) < HEARTBEAT_TIMEOUT_S
        return VehicleTelemetry(**values)

    def heartbeat_age_s(self) -> float:
        with self._cond:
            last = self._values.get("last_heartbeat_s", -math.inf)
        return self._clock() - last

    def wait_for(self, predicate: Callable[[VehicleTelemetry], bool], timeout_s: float, what: str) -> VehicleTelemetry:
        """Block until ``predicate(snapshot)`` holds; LinkError("timed out ... waiting for WHAT").

        Re-checks on every update and at least every 0.2 s (for conditions on time).
        """
        deadline = self._clock() + timeout_s
        while True:
            snapshot = self.snapshot()
            if predicate(snapshot):
                return snapshot
            remaining = deadline - self._clock()
            if self._closed:
                raise LinkError(f"link closed while waiting for {what}")
            if remaining <= 0:
                raise LinkError(f"timed out after {timeout_s:g} s waiting for {what} "
                                f"(mode {snapshot.flight_mode}, armed {snapshot.armed}, "
                                f"landed state {snapshot.landed_state}, link alive {snapshot.link_alive})")
            with self._cond:
                self._cond.wait(min(remaining, 0.2))

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()


class LinkMonitor:
    """A daemon thread that watches HEARTBEAT age and calls back on alive/lost changes."""

    def __init__(self, store: TelemetryStore, name: str, period_s: float = 0.1) -> None:
        self._store = store
        self._period_s = period_s
        self._callbacks: list[LinkCallback] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._alive = False
        self.lost_count = 0
        self._thread = threading.Thread(target=self._run, name=f"{name}-link-monitor", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def add_callback(self, callback: LinkCallback) -> None:
        with self._lock:
            self._callbacks.append(callback)

    def _run(self) -> None:
        while not self._stop.wait(self._period_s):
            alive = self._store.heartbeat_age_s() < HEARTBEAT_TIMEOUT_S
            if alive == self._alive:
                continue
            self._alive = alive
            if alive:
                log.info("autopilot link up")
            else:
                self.lost_count += 1
                log.warning("autopilot link lost: no HEARTBEAT for %.1f s", HEARTBEAT_TIMEOUT_S)
            with self._lock:
                callbacks = list(self._callbacks)
            for callback in callbacks:
                try:
                    callback(alive)
                except Exception:
                    log.exception("link change callback failed")

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
