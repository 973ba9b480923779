"""The zenoh swarm bus of one agent: team messages in and out, radar in, peers' liveliness.

A :class:`SwarmBus` is a context manager around one zenoh session. What it declares on open
comes from the topic table (:data:`sitl_bridge.bus.topics.TOPICS`), today:

- a publisher on its own team key ``swarmsearch/<id>/uav/<i>/team`` (topics the agent
  publishes);
- subscribers on the team wildcard ``swarmsearch/<id>/uav/*/team`` (subscriber role
  ``agent:all``) and on its own radar key ``swarmsearch/<id>/uav/<i>/radar`` (``agent:own``);
- a liveliness subscriber (with history, so peers already up are reported at once) on
  ``swarmsearch/<id>/uav/*/alive``, then its liveliness token ``swarmsearch/<id>/uav/<i>/alive``.

A :class:`SwarmFeed` publishes the topics the table gives the ``feed`` role (radar for any
UAV, world truth).

Every incoming sample is validated (:mod:`sitl_bridge.bus.messages`) against the bus clock; a
refused one is dropped and counted by reason (``oversized``, ``decode``, ``schema``,
``invalid``, ``stale``, ``future``, ``spoofed`` (the ``uav`` field does not match the key),
``bad_key``, ``own_echo`` (our own team messages come back to our wildcard subscriber),
``overflow`` (a full queue dropped its oldest entry), ``not_put`` and ``internal``); nothing
raises into zenoh's threads. Valid messages go to bounded queues that the agent's decision
loop drains with :meth:`SwarmBus.poll_team`, :meth:`~SwarmBus.poll_radar` and
:meth:`~SwarmBus.poll_peer_events` (thread-safe), or to callbacks if given (called on zenoh's
threads, instead of queueing).

Configuration (:func:`zenoh_config`): by default a zenoh peer with zenoh's own defaults
(listen on ``tcp/[::]:0``, multicast scouting on 224.0.0.224:7446), which needs no router
and no file. A JSON5 file (``zenoh.Config.from_file``) gives endpoints, routers, TLS and
access control; ``listen`` / ``connect`` endpoints, ``multicast_scouting`` and ``lease_s``
override it.

What works here (checked in this sandbox, zenoh 1.10.2): two peers with the default
configuration, in one process or in two, find each other by multicast scouting within
about 0.1-0.5 s (over eth0; ``lo`` has no MULTICAST flag, so a host with no multicast-capable
interface would not scout). Explicit endpoints always work: peer A listens on
``tcp/127.0.0.1:<port>`` and peer B connects to it, with multicast scouting off, which is
what the tests use so that concurrent test runs on one machine never meet. A peer whose
connect endpoint is not up yet still opens and keeps retrying in the background. A closed
session's liveliness token disappears at once for its peers; a killed process's only when
its transport lease runs out (zenoh's default 10 s; ``lease_s=1`` makes it about 1 s).
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from sitl_bridge.bus import topics
from sitl_bridge.bus.config import BusError, first_line, zenoh_config
from sitl_bridge.bus.messages import (
    DEFAULT_LIMITS,
    MessageError,
    MessageLimits,
    RadarMessage,
    TeamMessage,
    WorldMessage,
    decode_message,
    encode,
)
from sitl_bridge.bus.schema import WireObject, layout_of, message_for_topic
from sitl_bridge.bus.topics import (
    AGENT,
    AGENT_ALL,
    AGENT_OWN,
    FEED,
    LIVELINESS,
    PUT,
    Topic,
    parse_uav_key,
    validate_swarm_id,
)
from sitl_bridge.bus.wire import DROP_REASONS

log = logging.getLogger(__name__)

BUS_DROP_REASONS = (*DROP_REASONS, "internal")
__all__ = ["BUS_DROP_REASONS", "BusError", "PeerEvent", "SwarmBus", "SwarmFeed", "zenoh_config"]
JSON_ENCODING = "application/json"


@dataclass(frozen=True)
class PeerEvent:
    """A peer's liveliness token appeared (alive=True) or went away, at ``at_s`` (bus clock)."""

    uav: int
    alive: bool
    at_s: float


class _Counters:
    """Thread-safe counters: drops by reason, accepted messages by topic."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.dropped = dict.fromkeys(BUS_DROP_REASONS, 0)
        self.accepted = dict.fromkeys(_agent_message_topics(), 0)
        self.published = 0
        self.published_bytes = 0

    def drop(self, reason: str) -> None:
        with self._lock:
            self.dropped[reason] = self.dropped.get(reason, 0) + 1

    def accept(self, topic: str) -> None:
        with self._lock:
            self.accepted[topic] += 1

    def count_published(self, n_bytes: int) -> None:
        with self._lock:
            self.published += 1
            self.published_bytes += n_bytes

    def snapshot(self) -> dict[str, Any]:
        with self._lock:
            return {"dropped": dict(self.dropped), "accepted": dict(self.accepted), "published": self.published,
                    "published_bytes": self.published_bytes}


def _agent_subscription(row: Topic) -> str | None:
    """How an agent subscribes to ``row``: ``"all"``, ``"own"`` or None (not at all)."""
    if AGENT_ALL in row.subscribers:
        return "all"
    if AGENT_OWN in row.subscribers:
        return "own"
    return None


def _agent_message_topics() -> tuple[str, ...]:
    """The message (put) topics an agent subscribes to, in table order."""
    return tuple(t.name for t in topics.TOPICS if t.kind == PUT and _agent_subscription(t) is not None)


class _Inbox:
    """A bounded, lock-protected FIFO; a full one drops its oldest entry (counted)."""

    def __init__(self, maxlen: int, counters: _Counters) -> None:
        self._items: deque[Any] = deque()
        self._maxlen = maxlen
        self._lock = threading.Lock()
        self._counters = counters

    def put(self, item: Any) -> None:
        with self._lock:
            if len(self._items) >= self._maxlen:
                self._items.popleft()
                self._counters.drop("overflow")
            self._items.append(item)

    def drain(self) -> list[Any]:
        with self._lock:
            items = list(self._items)
            self._items.clear()
        return items


class SwarmBus:
    """One UAV's side of the swarm bus (see the module docstring).

    swarm_id, uav: who we are. config: a ready ``zenoh.Config`` (see :func:`zenoh_config`;
    default: zenoh's defaults, a peer). limits: what incoming messages must respect.
    clock: seconds on the messages' time base (default ``time.time``; a sped-up simulation
    passes its own). queue_size: capacity of each inbox. on_team(msg, heard_s),
    on_radar(msg, heard_s), on_peer(PeerEvent): optional callbacks, called on zenoh's threads
    instead of queueing. subscribe_radar: False for a bus that only needs the team.
    """

    def __init__(self, swarm_id: str, uav: int, *, config: Any = None,
                 limits: MessageLimits = DEFAULT_LIMITS, clock: Callable[[], float] = time.time,
                 queue_size: int = 256,
                 on_team: Callable[[TeamMessage, float], None] | None = None,
                 on_radar: Callable[[RadarMessage, float], None] | None = None,
                 on_peer: Callable[[PeerEvent], None] | None = None,
                 subscribe_radar: bool = True) -> None:
        self.swarm_id = validate_swarm_id(swarm_id)
        if isinstance(uav, bool) or not isinstance(uav, int) or not 0 <= uav < limits.max_uav:
            raise ValueError(f"uav must be an integer in [0, {limits.max_uav}), got {uav!r}")
        if queue_size < 1:
            raise ValueError(f"queue_size must be >= 1, got {queue_size}")
        self.uav = uav
        self.limits = limits
        self.clock = clock
        self._config = config
        self._subscribe_radar = subscribe_radar
        self._on_message: dict[str, Callable[[Any, float], None] | None] = {"team": on_team, "radar": on_radar}
        self._on_peer = on_peer
        self.counters = _Counters()
        self._inboxes = {name: _Inbox(queue_size, self.counters) for name in _agent_message_topics()}
        self._peer_in = _Inbox(queue_size, self.counters)
        self._alive: set[int] = set()
        self._alive_lock = threading.Lock()
        self._own_keys = {row.name: row.key(swarm_id, uav) for row in topics.published_by(AGENT)}
        self._session: Any = None
        self._entities: list[Any] = []
        self._publishers: dict[str, Any] = {}

    def subscriptions(self) -> list[tuple[Topic, str]]:
        """(topic, key expression) of every topic this agent subscribes to, in table order:
        every UAV's key for role ``agent:all``, its own for ``agent:own``."""
        out = []
        for row in topics.TOPICS:
            scope = _agent_subscription(row)
            if scope is None or (row.name == "radar" and not self._subscribe_radar):
                continue
            out.append((row, row.wildcard(self.swarm_id) if scope == "all" else row.key(self.swarm_id, self.uav)))
        return out

    def own_keys(self) -> dict[str, str]:
        """Topic name -> this UAV's key, for every topic the table lets an agent publish."""
        return dict(self._own_keys)

    # ------------------------------------------------------------------ lifecycle

    def open(self) -> SwarmBus:
        """Open the zenoh session and declare everything (publishers, subscribers, then
        liveliness subscribers and last the own liveliness tokens). Raises BusError."""
        import zenoh

        if self._session is not None:
            return self
        try:
            self._session = zenoh.open(self._config if self._config is not None else zenoh.Config())
        except zenoh.ZError as exc:
            raise BusError(f"cannot open the zenoh session: {first_line(exc)}") from None
        try:
            s = self._session
            for row in topics.published_by(AGENT):
                if row.kind == PUT:
                    self._publishers[row.name] = s.declare_publisher(
                        self._own_keys[row.name], encoding=zenoh.Encoding(JSON_ENCODING))
            subscriptions = self.subscriptions()
            for row, key_expr in subscriptions:
                if row.kind == PUT:
                    self._entities.append(s.declare_subscriber(key_expr, self._message_handler(row.name)))
            live = s.liveliness()
            for row, key_expr in subscriptions:
                if row.kind == LIVELINESS:
                    self._entities.append(live.declare_subscriber(key_expr, self._liveliness_sample, history=True))
            for row in topics.published_by(AGENT):
                if row.kind == LIVELINESS:
                    self._entities.append(live.declare_token(self._own_keys[row.name]))
        except zenoh.ZError as exc:
            self.close()
            raise BusError(f"cannot declare the swarm bus entities: {first_line(exc)}") from None
        log.info("swarm bus open: swarm %s uav %d zid %s", self.swarm_id, self.uav, self._session.zid())
        return self

    def close(self) -> None:
        """Leave the bus: the liveliness token goes first, then subscribers, then the session."""
        session, self._session = self._session, None
        if session is None:
            return
        for entity in reversed(self._entities):
            try:
                entity.undeclare()
            except Exception:  # closing must go on whatever one entity says
                log.debug("undeclare failed", exc_info=True)
        self._entities.clear()
        self._publishers.clear()
        try:
            session.close()
        except Exception as exc:  # zenoh.ZError "close operation timed out" on a starved machine: leaving anyway
            log.warning("the zenoh session did not close cleanly: %s", first_line(exc))

    def __enter__(self) -> SwarmBus:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def is_open(self) -> bool:
        return self._session is not None

    def peers_connected(self) -> int:
        """How many zenoh peers the session has links with (0 before discovery)."""
        return 0 if self._session is None else len(self._session.info.peers_zid())

    # ------------------------------------------------------------------ out

    def publish(self, msg: WireObject) -> int:
        """Validate, encode and publish one of the own messages (a topic the table lets the
        agent publish, on this UAV's key); returns the payload size."""
        name = layout_of(type(msg)).topic.name
        publisher = self._publishers.get(name)
        if publisher is None:
            if self._session is None:
                raise BusError("the swarm bus is not open")
            raise ValueError(f"an agent does not publish {name} messages (see the topic table)")
        claimed = getattr(msg, "uav", None)
        if claimed != self.uav:
            raise ValueError(f"this bus speaks for uav {self.uav}, the message claims uav {claimed}")
        payload = encode(msg, self.limits)
        publisher.put(payload)
        self.counters.count_published(len(payload))
        return len(payload)

    def publish_team(self, msg: TeamMessage) -> int:
        """Validate, encode and publish the own team message; returns the payload size."""
        return self.publish(msg)

    # ------------------------------------------------------------------ in (drained by the agent)

    def poll(self, topic: str) -> list[tuple[Any, float]]:
        """Valid messages of ``topic`` since the last call, with the bus time they arrived."""
        return self._inboxes[topic].drain()

    def poll_team(self) -> list[tuple[TeamMessage, float]]:
        """Valid peers' team messages since the last call, with the bus time they arrived."""
        return self.poll("team")

    def poll_radar(self) -> list[tuple[RadarMessage, float]]:
        """Valid radar messages for this UAV since the last call, with arrival time."""
        return self.poll("radar")

    def poll_peer_events(self) -> list[PeerEvent]:
        """Peers' liveliness changes since the last call, in arrival order."""
        return self._peer_in.drain()

    def alive_peers(self) -> set[int]:
        """UAV indices whose liveliness token is present now (ourselves excluded)."""
        with self._alive_lock:
            return set(self._alive)

    def stats(self) -> dict[str, Any]:
        """Counters: dropped by reason, accepted by topic, published (messages and payload bytes)."""
        return self.counters.snapshot()

    # ------------------------------------------------------------------ zenoh threads

    def _message_handler(self, topic: str) -> Callable[[Any], None]:
        return lambda sample: self._guarded(lambda smp: self._handle_message(topic, smp), sample)

    def _liveliness_sample(self, sample: Any) -> None:
        self._guarded(self._handle_liveliness, sample)

    def _guarded(self, handler: Callable[[Any], None], sample: Any) -> None:
        try:
            handler(sample)
        except MessageError as err:
            self.counters.drop(err.reason)
            log.debug("dropped %s on %s: %s", err.reason, sample.key_expr, err)
        except Exception:  # nothing may escape into zenoh's threads
            self.counters.drop("internal")
            log.exception("swarm bus handler failed on %s", getattr(sample, "key_expr", "?"))

    def _payload(self, sample: Any) -> bytes:
        import zenoh

        if sample.kind != zenoh.SampleKind.PUT:
            raise MessageError("not_put", "payload", f"a {sample.kind} sample, not a PUT")
        if len(sample.payload) > self.limits.max_bytes:
            raise MessageError("oversized", "payload", f"{len(sample.payload)} bytes")
        return sample.payload.to_bytes()

    def _handle_message(self, topic: str, sample: Any) -> None:
        key = str(sample.key_expr)
        if key == self._own_keys.get(topic):
            raise MessageError("own_echo", "key", f"our own {topic} message")
        now_s = self.clock()
        msg: object = decode_message(message_for_topic(topic), self._payload(sample), now_s=now_s, key=key,
                             limits=self.limits)
        self.counters.accept(topic)
        callback = self._on_message.get(topic)
        if callback is not None:
            callback(msg, now_s)
        else:
            self._inboxes[topic].put((msg, now_s))

    def _handle_liveliness(self, sample: Any) -> None:
        import zenoh

        try:
            _, uav, topic = parse_uav_key(str(sample.key_expr))
        except ValueError as exc:
            raise MessageError("bad_key", "key", str(exc)) from None
        if topic != "alive" or uav == self.uav:
            return
        alive = sample.kind == zenoh.SampleKind.PUT
        with self._alive_lock:
            if alive:
                self._alive.add(uav)
            else:
                self._alive.discard(uav)
        event = PeerEvent(uav=uav, alive=alive, at_s=self.clock())
        if self._on_peer is not None:
            self._on_peer(event)
        else:
            self._peer_in.put(event)


class SwarmFeed:
    """The simulator's side of the bus: publishes radar scans for any UAV and world truth.

    Used by the autopilot server (or a real radar driver written in Python). A context
    manager around its own zenoh session; ``config`` as for :class:`SwarmBus`.
    """

    def __init__(self, swarm_id: str, *, config: Any = None, limits: MessageLimits = DEFAULT_LIMITS) -> None:
        self.swarm_id = validate_swarm_id(swarm_id)
        self.limits = limits
        self._config = config
        self._session: Any = None
        self._publishers: dict[str, Any] = {}

    def open(self) -> SwarmFeed:
        import zenoh

        if self._session is None:
            try:
                self._session = zenoh.open(self._config if self._config is not None else zenoh.Config())
            except zenoh.ZError as exc:
                raise BusError(f"cannot open the zenoh session: {first_line(exc)}") from None
        return self

    def close(self) -> None:
        session, self._session = self._session, None
        if session is not None:
            for pub in self._publishers.values():
                pub.undeclare()
            self._publishers.clear()
            session.close()

    def __enter__(self) -> SwarmFeed:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _put(self, key: str, payload: bytes) -> None:
        import zenoh

        if self._session is None:
            raise BusError("the swarm feed is not open")
        pub = self._publishers.get(key)
        if pub is None:
            pub = self._publishers[key] = self._session.declare_publisher(key, encoding=zenoh.Encoding(JSON_ENCODING))
        pub.put(payload)

    def publish(self, msg: WireObject) -> int:
        """Publish a message of a topic the table gives the feed, on its key (a per-UAV
        topic: the key of ``msg.uav``); returns the payload size."""
        row = layout_of(type(msg)).topic
        if FEED not in row.publishers:
            raise ValueError(f"the feed does not publish {row.name} messages (see the topic table)")
        payload = encode(msg, self.limits)
        self._put(row.key(self.swarm_id, getattr(msg, "uav", None)) if row.per_uav else row.key(self.swarm_id), payload)
        return len(payload)

    def publish_radar(self, msg: RadarMessage) -> int:
        """Publish a radar scan on UAV ``msg.uav``'s radar key; returns the payload size."""
        return self.publish(msg)

    def publish_world(self, msg: WorldMessage) -> int:
        """Publish ground truth on the world key; returns the payload size."""
        return self.publish(msg)
