"""The simulated-autopilot server: one process, one thread, N vehicles over MAVLink/UDP.

One non-blocking ``selectors`` loop receives every datagram as it arrives (answers go out
at once, so command latency does not wait for a tick) and runs the simulation in ticks of
``1 / rate_hz`` simulated seconds, paced against an injectable clock at ``speed`` times
real time. A tick: the fleet steps, then each vehicle sends the telemetry that is due.

Ports (PX4 SITL): vehicle i binds ``bind_base_port + i`` (0: any free port) and sends to
``target_host:base_port + i`` (or ``target_ports[i]``) until a client talks to it; with ``gcs`` set, a second link
per vehicle binds ``gcs_bind_base_port + i`` and sends to the ground station address.
Simulated time maps to Unix time as ``unix_at_start + sim_seconds`` (tlogs, SYSTEM_TIME, radar
stamps). With ``signing_key`` (MAVLink 2 signing, :mod:`sitl_bridge.mavlink.signing_session`)
every vehicle signs what it sends and refuses unsigned (except radio status and the like),
wrongly signed and replayed frames, counted by reason in :meth:`SitlServer.rejects`; its
timestamps are persisted in ``signing_state_path`` so a restart cannot reopen replays.
With ``clock_epoch_unix_s`` set (the swarm launcher gives the same epoch to every
agent), ``unix_at_start = epoch + (unix_now - epoch) * speed``, so a stamp reads
``epoch + (unix - epoch) * speed`` in every process: the swarm clock at ``speed``.
"""

from __future__ import annotations

import contextlib
import logging
import selectors
import threading
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import common as mavlink

from sitl_bridge.autopilot.encoders import HOT_CLASSES, MessageBuilder, TelemetrySnapshot
from sitl_bridge.autopilot.modes import FlightMode
from sitl_bridge.mavlink.fastframe import frame_v2
from sitl_bridge.mavlink.framing import FrameDecoder, RejectCounters
from sitl_bridge.mavlink.signing_session import SigningSession, TimestampStore
from sitl_bridge.mavlink.tlog import TlogWriter
from sitl_bridge.sitl.fleet import Fleet, FleetConfig, WorldTruth
from sitl_bridge.sitl.pacing_clock import Clock, SystemClock
from sitl_bridge.sitl.personalities import personality_of
from sitl_bridge.sitl.serial_pty import SerialPtyLink
from sitl_bridge.sitl.udp_link import MAX_DATAGRAM_BYTES, UdpLink

if TYPE_CHECKING:
    from sitl_bridge.sitl.radar import WorldPublisher

log = logging.getLogger(__name__)

#: Past this many wall seconds behind schedule the loop stops catching up (real time lost).
MAX_LAG_S = 0.25


def swarm_time_at(unix_s: float, speed: float, epoch_unix_s: float | None) -> float:
    """The swarm clock at Unix time ``unix_s``: Unix time itself without an epoch, else
    ``epoch + (unix_s - epoch) * speed``."""
    if epoch_unix_s is None:
        return unix_s
    return epoch_unix_s + (unix_s - epoch_unix_s) * speed


@dataclass(frozen=True)
class ServerConfig:
    """Where the vehicles listen and send, how fast time runs, where tlogs go."""

    fleet: FleetConfig
    speed: float = 1.0
    rate_hz: float = 100.0
    bind_host: str = "0.0.0.0"
    bind_base_port: int = 14580
    target_host: str = "127.0.0.1"
    base_port: int = 14540
    target_ports: tuple[int, ...] | None = None
    gcs: tuple[str, int] | None = None
    gcs_bind_base_port: int = 18570
    tlog_dir: Path | None = None
    stats_interval_s: float = 10.0
    clock_epoch_unix_s: float | None = None
    signing_key: bytes | None = field(default=None, repr=False)
    signing_state_path: Path | None = None
    #: also expose every vehicle on a pseudo-terminal paced at this baud rate (sitl.serial_pty); None: no
    serial_baud: int | None = None

    def __post_init__(self) -> None:
        if not 0.01 <= self.speed <= 100.0:
            raise ValueError(f"speed must be in [0.01, 100], got {self.speed}")
        if not 10.0 <= self.rate_hz <= 1000.0:
            raise ValueError(f"rate_hz must be in [10, 1000], got {self.rate_hz}")
        if self.target_ports is not None and len(self.target_ports) != self.fleet.n_vehicles:
            raise ValueError(f"target_ports needs one port per vehicle ({self.fleet.n_vehicles}), "
                             f"got {len(self.target_ports)}")


class VehicleIO:
    """Sockets, codec, schedule and tlog of one vehicle."""

    def __init__(self, index: int, fleet: Fleet, config: ServerConfig,
                 signing: SigningSession | None = None) -> None:
        ap = fleet.autopilots[index]
        self.index, self.ap = index, ap
        heartbeat_s = min(1.0, config.speed)  # one heartbeat per wall second at least
        personality = personality_of(ap.config.dialect)
        self.schedule = personality.schedule(heartbeat_interval_s=heartbeat_s)
        self.builder = MessageBuilder(ap, index, fleet.origin)
        self.handler = personality.handler(ap, self.schedule, self.builder, fleet.origin)
        self.encoder = mavlink.MAVLink(None, srcSystem=ap.config.sysid, srcComponent=ap.config.compid)
        self.signing = signing
        if signing is not None:
            signing.attach(self.encoder)
        self.links: list[UdpLink] = []
        self.decoders: dict[int, FrameDecoder] = {}
        self.tlog: TlogWriter | None = None
        self.sent_by_msgid: Counter[int] = Counter()
        self.announced: tuple[FlightMode, bool] | None = None  # (mode, armed) of the last heartbeat
        self.boots_seen = ap.boots
        bind_port = config.bind_base_port + index if config.bind_base_port else 0
        target_port = config.target_ports[index] if config.target_ports else config.base_port + index
        self._add_link("api", (config.bind_host, bind_port), (config.target_host, target_port))
        if config.gcs is not None:
            gcs_port = config.gcs_bind_base_port + index if config.gcs_bind_base_port else 0
            self._add_link("gcs", (config.bind_host, gcs_port), config.gcs)
        if config.serial_baud:
            serial = SerialPtyLink(f"vehicle{ap.config.sysid}-serial", config.serial_baud)
            self.links.append(serial)  # type: ignore[arg-type]
            # PX4's MAVLink instance on a UART: half the line's bytes (mavlink_main.cpp, _baudrate / 20),
            # per simulated second; one schedule serves all of the vehicle's links, so all of them are thinned
            self.schedule.limit_data_rate(config.serial_baud / 20.0 / config.speed)
            self.decoders[serial.fileno()] = FrameDecoder(self.signing)
        if config.tlog_dir is not None:
            self.tlog = TlogWriter(Path(config.tlog_dir) / f"vehicle{ap.config.sysid}.tlog")

    def _add_link(self, kind: str, bind: tuple[str, int], remote: tuple[str, int]) -> None:
        link = UdpLink(f"vehicle{self.ap.config.sysid}-{kind}", bind, remote)
        self.links.append(link)
        self.decoders[link.fileno()] = FrameDecoder(self.signing)

    def rejects(self) -> RejectCounters:
        total = RejectCounters(self.handler.rejects)
        for decoder in self.decoders.values():
            total.update(decoder.rejects)
        return total

    def close(self) -> None:
        for link in self.links:
            link.close()
        if self.tlog is not None:
            self.tlog.close()


class SitlServer:
    """N simulated PX4-like vehicles behind UDP sockets (see module docstring)."""

    def __init__(self, config: ServerConfig, clock: Clock | None = None, world: WorldTruth | None = None,
                 publisher: WorldPublisher | None = None) -> None:
        self.config = config
        self.publisher = publisher
        self.clock = clock or SystemClock()
        self.fleet = Fleet(config.fleet, world)
        self.sim_time_s = 0.0
        self.dt_s = 1.0 / config.rate_hz
        self.unix_start_s = swarm_time_at(self.clock.unix(), config.speed, config.clock_epoch_unix_s)
        self.ticks = 0
        self.lag_resets = 0
        self._stop = threading.Event()
        self._selector = selectors.DefaultSelector()
        self.vehicles: list[VehicleIO] = []
        self.signing_store = None if config.signing_key is None else TimestampStore(config.signing_state_path)
        try:
            for i in range(self.fleet.n):
                vio = VehicleIO(i, self.fleet, config, self._signing_session())
                self.vehicles.append(vio)
                for link in vio.links:
                    self._selector.register(link.sock, selectors.EVENT_READ, (vio, link))
        except OSError:
            self.close()
            raise
        self._snapshot = TelemetrySnapshot(self.fleet.batch, self.fleet.origin,
                                           local_origins_ned_m=self.fleet.local_origins_ned_m())
        self.wall_start_s: float | None = None

    def _signing_session(self) -> SigningSession | None:
        """One vehicle's signing (its own streams; the persisted mark is shared)."""
        if self.config.signing_key is None or self.signing_store is None:
            return None
        return SigningSession(self.config.signing_key, self.signing_store, link_id=0, clock=self.clock.unix)

    # ------------------------------------------------------------------ time

    def unix_us(self) -> int:
        """Simulated time as Unix microseconds."""
        return int((self.unix_start_s + self.sim_time_s) * 1e6)

    # ------------------------------------------------------------------ sending

    def _send(self, vio: VehicleIO, messages: list) -> None:
        """Frame, log and send messages: pymavlink messages, or (class, payload) pairs of
        the hot streams (framed by :func:`.fastframe.frame_v2`, byte for byte the same)."""
        if not messages:
            return
        enc, tlog, stamp, sent = vio.encoder, vio.tlog, self.unix_us(), vio.sent_by_msgid
        signing = vio.signing
        if signing is not None:
            signing.before_send(len(messages))
        chunk = bytearray()
        for msg in messages:
            if type(msg) is tuple:
                cls, payload = msg
                if signing is None:
                    frame = frame_v2(cls, payload, enc.seq, enc.srcSystem, enc.srcComponent)
                else:  # pymavlink frames and signs the ready payload
                    frame = mavlink.MAVLink_message(cls.id, cls.msgname)._pack(enc, cls.crc_extra, payload)
                sent[cls.id] += 1
            else:
                frame = msg.pack(enc)
                sent[msg.id] += 1
            enc.seq = (enc.seq + 1) & 0xFF
            if tlog is not None:
                tlog.write(frame, stamp)
            if len(chunk) + len(frame) > MAX_DATAGRAM_BYTES:
                for link in vio.links:
                    link.send(chunk)
                chunk = bytearray()
            chunk += frame
        for link in vio.links:
            link.send(chunk)

    def _flush_replies(self, vio: VehicleIO) -> None:
        """Send what the vehicle queued; a mode or arming change goes out in a heartbeat at
        once, not at the next 1 Hz one (clients wait for it to confirm a mode switch)."""
        handler = vio.handler
        out = list(handler.outbox)
        handler.outbox.clear()
        state = (vio.ap.state.mode, vio.ap.state.armed)
        # isinstance, not the msg's ``id``: STATUSTEXT has a field called ``id`` (0)
        if state != vio.announced and not any(isinstance(m, mavlink.MAVLink_heartbeat_message) for m in out):
            out.append(vio.builder.heartbeat(self._snapshot, self.sim_time_s))
        for msg in out:
            if isinstance(msg, mavlink.MAVLink_heartbeat_message):
                vio.announced = state
        if handler.deferred_requests:
            for msgid in handler.deferred_requests:
                msg = vio.builder.build(msgid, self._snapshot, self.sim_time_s)
                if msg is not None:
                    out.append(msg)
            handler.deferred_requests.clear()
        self._send(vio, out)

    # ------------------------------------------------------------------ receiving

    def _receive(self, vio: VehicleIO, link: UdpLink) -> None:
        decoder = vio.decoders[link.fileno()]
        for data, addr in link.receive():
            messages = decoder.decode(data)
            if not messages:
                continue
            link.note_peer(addr, self.clock.monotonic())
            stamp = self.unix_us()
            for msg in messages:
                if vio.tlog is not None:
                    vio.tlog.write(msg.get_msgbuf(), stamp)
                vio.handler.handle(msg, self.sim_time_s)
        self._flush_replies(vio)

    def poll(self, timeout_s: float) -> None:
        """Handle every datagram that arrives within ``timeout_s`` (at least one wait)."""
        for key, _ in self._selector.select(max(0.0, timeout_s)):
            vio, link = key.data
            self._receive(vio, link)

    # ------------------------------------------------------------------ simulation

    def swarm_stamp_s(self) -> float:
        """The stamp for radar and world truth now. With a clock epoch it is the shared swarm
        clock read from this process's wall clock (what every agent given the epoch computes),
        so a server that falls behind real time (lag resets) cannot drag the agents' clocks
        apart; the positions then lag the stamp by the server's lag, which its statistics
        report. Without an epoch: ``unix_at_start + sim_seconds``."""
        if self.config.clock_epoch_unix_s is None:
            return self.unix_start_s + self.sim_time_s
        return swarm_time_at(self.clock.unix(), self.config.speed, self.config.clock_epoch_unix_s)

    def tick(self) -> None:
        """One simulation step, then the telemetry that is due."""
        self.fleet.step(self.sim_time_s, self.dt_s)
        self.sim_time_s += self.dt_s
        self.ticks += 1
        now = self.sim_time_s
        if self.publisher is not None:
            self.publisher.on_tick(now, self.swarm_stamp_s(), self.fleet)
        snap = self._snapshot = TelemetrySnapshot(self.fleet.batch, self.fleet.origin, now,
                                                  self.fleet.local_origins_ned_m())
        unix_us = self.unix_us()
        battery = self.fleet.battery_pct.tolist()
        for vio in self.vehicles:
            if vio.ap.boots != vio.boots_seen:
                vio.boots_seen = vio.ap.boots
                vio.schedule.reset(now)
            vio.handler.tick(now)
            due = vio.schedule.due(now)
            builder = vio.builder
            builder.unix_time_us, builder.battery_pct = unix_us, battery[vio.index]
            out = vio.handler.outbox
            for msgid in due:
                hot = HOT_CLASSES.get(msgid)
                if hot is not None:
                    out.append((hot, snap.payload(msgid, vio.index)))
                    continue
                msg = builder.build(msgid, snap, now)
                if msg is not None:
                    out.append(msg)
            self._flush_replies(vio)

    def serve(self, duration_s: float | None = None) -> None:
        """Run until :meth:`stop` (or ``duration_s`` wall seconds); closes nothing."""
        clock, speed, dt = self.clock, self.config.speed, self.dt_s
        start = self.wall_start_s = clock.monotonic()
        next_tick = start
        next_stats = start + self.config.stats_interval_s
        next_housekeeping = start + 1.0
        while not self._stop.is_set():
            now = clock.monotonic()
            if duration_s is not None and now - start >= duration_s:
                break
            if now >= next_tick:
                self.poll(0.0)
                self.tick()
                next_tick += dt / speed
                if now - next_tick > MAX_LAG_S:
                    self.lag_resets += 1
                    next_tick = now
                if now >= next_housekeeping:
                    next_housekeeping = now + 1.0
                    for vio in self.vehicles:
                        for link in vio.links:
                            link.expire_peers(now)
                if now >= next_stats:
                    next_stats = now + self.config.stats_interval_s
                    self.log_stats(logging.INFO)
                continue
            self.poll(next_tick - now)

    def stop(self) -> None:
        """Ask :meth:`serve` to return (thread-safe)."""
        self._stop.set()

    # ------------------------------------------------------------------ reporting

    def real_time_factor(self) -> float:
        """Simulated seconds per (wall second x speed) since :meth:`serve` started."""
        if self.wall_start_s is None:
            return 0.0
        wall = self.clock.monotonic() - self.wall_start_s
        return self.sim_time_s / (wall * self.config.speed) if wall > 0 else 0.0

    def rejects(self) -> RejectCounters:
        total = RejectCounters()
        for vio in self.vehicles:
            total.update(vio.rejects())
        return total

    def log_stats(self, level: int = logging.INFO) -> None:
        """One line with time, real-time factor, crashes and rejected input by kind."""
        log.log(level, "sim t=%.1fs rtf=%.3f ticks=%d lag_resets=%d crashes=%d rejected input: %s",
                self.sim_time_s, self.real_time_factor(), self.ticks, self.lag_resets, self.fleet.crashes,
                self.rejects().summary())
        for vio in self.vehicles:
            rejects = vio.rejects()
            if rejects:
                log.log(level, "vehicle %d rejected input: %s", vio.ap.config.sysid, rejects.summary())

    def addresses(self) -> list[tuple[str, int]]:
        """Local (host, port) of each vehicle's API link."""
        return [vio.links[0].local_address for vio in self.vehicles]

    def close(self) -> None:
        """Close sockets and tlogs (idempotent)."""
        for vio in self.vehicles:
            for link in vio.links:
                with contextlib.suppress(KeyError, ValueError):
                    self._selector.unregister(link.sock)
            vio.close()
        self.vehicles = []
        self._selector.close()
