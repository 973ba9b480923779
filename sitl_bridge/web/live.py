"""The live page: a swarm watcher's world truth and team messages pushed to every open page.

:class:`LiveFeed` polls a :class:`~sitl_bridge.swarm.watch.SwarmWatcher`'s snapshot on its own
thread (10 Hz by default), broadcasts a ``world`` message whenever a new world truth arrived
and a ``status`` message about once a second (waiting and why, or live, with the drop
counts). While no world truth has come it says why in words: no zenoh peer connected (the
endpoint is unreachable, or nothing runs there) or peers but nothing on the world key (a
wrong swarm id); the reason is logged once after ``warn_after_s``. Malformed world or team
samples are dropped and counted by the watcher (never shown); a rise in the count is logged.
"""

from __future__ import annotations

import logging
import threading
import time
from typing import Any

from sitl_bridge.bus.topics import world_key
from sitl_bridge.swarm.watch import SwarmSnapshot, SwarmWatcher
from sitl_bridge.web import pages
from sitl_bridge.web.address import DEFAULT_HOST
from sitl_bridge.web.server import PageServer

log = logging.getLogger(__name__)


def waiting_reason(swarm_id: str, peers: int | None, waited_s: float, endpoints: str = "") -> str:
    """Why no world truth has come after ``waited_s`` seconds, in words. peers: zenoh peers
    and routers connected (None: unknown). endpoints: the zenoh endpoints tried, for the text."""
    key = world_key(swarm_id)
    head = f"waiting for world truth on {key} ({waited_s:.0f} s)"
    if peers is None:
        return head
    if peers == 0:
        where = f" at {endpoints}" if endpoints else ""
        return (f"{head}: no zenoh peer or router connected{where}: is the swarm running and the endpoint "
                "reachable from here?")
    return (f"{head}: {peers} zenoh peer(s) connected but none publishes that key: is --swarm-id {swarm_id} "
            "the simulator's swarm id?")


class LiveFeed:
    """Pushes ``watcher``'s snapshots to ``server`` (see the module docstring) and gives each
    new page ``hello``, the latest ``world`` and a ``status``.

    box_m: (east, north, up) metres of the scenario box, or None. clock_origin_s: the stamp
    the page's clock counts from (the swarm's clock epoch), or None. endpoints: the zenoh
    endpoints in words, for the waiting reason.
    """

    def __init__(self, server: PageServer, watcher: SwarmWatcher, *, box_m: tuple[float, float, float] | None = None,
                 clock_origin_s: float | None = None, endpoints: str = "", period_s: float = 0.1,
                 warn_after_s: float = 10.0) -> None:
        self._server, self._watcher = server, watcher
        self.swarm_id = watcher.swarm_id
        self._hello = pages.hello(mode="live", swarm_id=self.swarm_id, world_key=world_key(self.swarm_id),
                                  box_m=box_m, clock_origin_s=clock_origin_s)
        self._endpoints, self._period_s, self._warn_after_s = endpoints, period_s, warn_after_s
        self._t0 = time.monotonic()
        self._lock = threading.Lock()
        self._latest_world: dict[str, Any] | None = None
        self._latest_status: dict[str, Any] = pages.status(watcher.snapshot(), self.reason())
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        server.set_greeting(self.greeting)

    def reason(self, snapshot: SwarmSnapshot | None = None) -> str:
        """Why the page waits ("" once world truth has come)."""
        snap = snapshot if snapshot is not None else self._watcher.snapshot()
        if snap.world is not None:
            return ""
        return waiting_reason(self.swarm_id, self._watcher.connected_peers(), time.monotonic() - self._t0,
                              self._endpoints)

    def greeting(self) -> list[dict[str, Any]]:
        """What a new page gets first: hello, the latest world (if any), the latest status."""
        with self._lock:
            first = [self._hello] + ([self._latest_world] if self._latest_world is not None else [])
            return [*first, self._latest_status]

    def start(self) -> LiveFeed:
        if self._thread is None:
            self._thread = threading.Thread(target=self._pump, name="swarmsearch-web-feed", daemon=True)
            self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5.0)

    def _pump(self) -> None:
        worlds_seen, dropped_total, warned = -1, 0, False
        next_status = 0.0
        while not self._stop.wait(self._period_s):
            snap = self._watcher.snapshot()
            if snap.worlds_seen != worlds_seen and snap.world is not None:
                worlds_seen = snap.worlds_seen
                update = pages.world_update(snap)
                with self._lock:
                    self._latest_world = update
                self._server.broadcast(update)  # type: ignore[arg-type]  # not None: world is set
            now = time.monotonic()
            if now >= next_status:
                next_status = now + 1.0
                reason = self.reason(snap)
                status = pages.status(snap, reason)
                with self._lock:
                    self._latest_status = status
                self._server.broadcast(status)
                if reason and not warned and now - self._t0 > self._warn_after_s:
                    warned = True
                    log.warning("%s", reason)
                dropped = sum(snap.dropped.values())
                if dropped > dropped_total:
                    log.warning("dropped %d malformed or refused bus message(s) so far: %s", dropped, snap.dropped)
                    dropped_total = dropped


class LivePage:
    """The live page of one swarm: the server bound first (a port in use fails before
    anything starts), then fed from a watcher with :meth:`start`."""

    def __init__(self, host: str = DEFAULT_HOST, port: int = 0) -> None:
        self.server = PageServer(host, port)
        self._feed: LiveFeed | None = None

    @property
    def url(self) -> str:
        return self.server.url

    def start(self, watcher: SwarmWatcher, **feed_options: Any) -> LivePage:
        """Serve the page and feed it from ``watcher`` (options: see :class:`LiveFeed`)."""
        self._feed = LiveFeed(self.server, watcher, **feed_options).start()
        self.server.start()
        return self

    def close(self) -> None:
        if self._feed is not None:
            self._feed.close()
        self.server.close()
