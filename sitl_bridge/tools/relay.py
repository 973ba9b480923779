"""A seeded lossy UDP relay: MAVLink (or any datagram) links with packet loss and jitter.

One relay forwards ``links`` UDP links, both ways. Link k listens on ``listen`` port + k
(the side the autopilot sends to: give the server ``--base-port`` = that port) and forwards
to ``forward`` port + k (where the agent listens, ``udpin://HOST:PORT``). Whatever the far
side answers goes back to the address the listening side last heard from. Picture::

    server vehicle k  --->  relay listen+k  ===lossy===>  agent forward+k
                      <---                  <==lossy====

Fault model (each direction alike, every datagram on its own, like Linux netem):

- drop with probability ``loss`` (Bernoulli);
- otherwise deliver after ``delay_ms + jitter`` where jitter is uniform in
  [-jitter_ms, +jitter_ms] (``dist="uniform"``, netem's default) or normal with standard
  deviation ``jitter_ms`` (``dist="normal"``), clipped at 0. ``delay_ms`` defaults to
  ``jitter_ms``, so ``--loss 0.2 --jitter-ms 50`` is netem's ``loss 20% delay 50ms 50ms``:
  each surviving datagram waits uniform 0-100 ms (mean 50 ms). Datagrams may therefore
  arrive out of order, as through netem.

Randomness comes from one ``numpy.random.Generator`` seeded with ``seed`` (one draw for
loss and one for delay per datagram, in arrival order), so a seeded run makes the same
decisions for the same arrival sequence. Times are wall seconds (``time.monotonic``).

Run it as ``python -m sitl_bridge.tools.relay --listen 127.0.0.1:24540 --forward
127.0.0.1:25540 --links 4 --loss 0.2 --jitter-ms 50 --seed 1``; it prints one line per link
once its sockets are bound, and on SIGINT/SIGTERM writes its counters (``--stats-json``).
"""

from __future__ import annotations

import argparse
import contextlib
import heapq
import json
import logging
import selectors
import signal
import socket
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

log = logging.getLogger(__name__)

Address = tuple[str, int]
DISTRIBUTIONS = ("uniform", "normal")


@dataclass(frozen=True)
class FaultModel:
    """Loss probability in [0, 1], delay and jitter in milliseconds (see the module doc)."""

    loss: float = 0.0
    jitter_ms: float = 0.0
    delay_ms: float | None = None
    dist: str = "uniform"

    def __post_init__(self) -> None:
        if not 0.0 <= self.loss <= 1.0:
            raise ValueError(f"loss must lie in [0, 1], got {self.loss}")
        if not 0.0 <= self.jitter_ms <= 10_000:
            raise ValueError(f"jitter_ms must lie in [0, 10000], got {self.jitter_ms}")
        if self.delay_ms is not None and not 0.0 <= self.delay_ms <= 10_000:
            raise ValueError(f"delay_ms must lie in [0, 10000], got {self.delay_ms}")
        if self.dist not in DISTRIBUTIONS:
            raise ValueError(f"dist must be one of {DISTRIBUTIONS}, got {self.dist!r}")

    @property
    def mean_delay_ms(self) -> float:
        return self.jitter_ms if self.delay_ms is None else self.delay_ms

    def draw(self, rng: np.random.Generator) -> float | None:
        """Seconds to hold one datagram, or None to drop it (two draws, always both)."""
        u_loss, u_delay = rng.random(), (rng.random() if self.dist == "uniform" else rng.standard_normal())
        if u_loss < self.loss:
            return None
        jitter = (2.0 * u_delay - 1.0) * self.jitter_ms if self.dist == "uniform" else u_delay * self.jitter_ms
        return max(0.0, self.mean_delay_ms + jitter) / 1e3


@dataclass
class DirectionStats:
    """Datagrams received, dropped by the fault model, sent, and those with nowhere to go."""

    received: int = 0
    dropped: int = 0
    sent: int = 0
    no_peer: int = 0
    send_errors: int = 0
    delay_s_sum: float = 0.0

    def as_dict(self) -> dict[str, float]:
        kept = self.received - self.dropped
        return {"received": self.received, "dropped": self.dropped, "sent": self.sent, "no_peer": self.no_peer,
                "send_errors": self.send_errors, "mean_delay_ms": 1e3 * self.delay_s_sum / kept if kept else 0.0}


@dataclass
class _Link:
    index: int
    listen: socket.socket
    far: socket.socket
    forward: Address
    near_peer: Address | None = None  # who last sent to the listening socket
    to_far: DirectionStats = field(default_factory=DirectionStats)
    to_near: DirectionStats = field(default_factory=DirectionStats)


def _udp_socket(bind: Address) -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        sock.bind(bind)
    except OSError:
        sock.close()
        raise
    sock.setblocking(False)
    return sock


class LossyRelay:
    """``links`` relayed UDP links (see the module docstring); a context manager.

    listen, forward: (host, port) of link 0; link k adds k to both ports (a listen port 0
    lets the OS choose each one: read :attr:`listen_addresses`). Call :meth:`serve` in a
    thread or the main loop; :meth:`stop` is thread-safe.
    """

    def __init__(self, listen: Address, forward: Address, model: FaultModel, seed: int, links: int = 1) -> None:
        if not 1 <= links <= 256:
            raise ValueError(f"links must lie in [1, 256], got {links}")
        self.model = model
        self.rng = np.random.default_rng(seed)
        self._selector = selectors.DefaultSelector()
        self._queue: list[tuple[float, int, socket.socket, bytes, Address, DirectionStats]] = []
        self._order = 0
        self._stop = threading.Event()
        self.links: list[_Link] = []
        try:
            for k in range(links):
                near = _udp_socket((listen[0], listen[1] + k if listen[1] else 0))
                link = _Link(k, near, _udp_socket((forward[0], 0)), (forward[0], forward[1] + k))
                self.links.append(link)
                far = link.far
                self._selector.register(near, selectors.EVENT_READ, (link, True))
                self._selector.register(far, selectors.EVENT_READ, (link, False))
        except OSError:
            self.close()
            raise

    @property
    def listen_addresses(self) -> list[Address]:
        return [link.listen.getsockname() for link in self.links]

    def _receive(self, link: _Link, from_near: bool, now: float) -> None:
        sock = link.listen if from_near else link.far
        while True:
            try:
                data, addr = sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # ICMP port unreachable of an earlier send, on Linux
                continue
            stats = link.to_far if from_near else link.to_near
            stats.received += 1
            if from_near:
                link.near_peer = addr
                out_sock, dest = link.far, link.forward
            elif link.near_peer is None:
                stats.no_peer += 1
                continue
            else:
                out_sock, dest = link.listen, link.near_peer
            hold_s = self.model.draw(self.rng)
            if hold_s is None:
                stats.dropped += 1
                continue
            stats.delay_s_sum += hold_s
            self._order += 1
            heapq.heappush(self._queue, (now + hold_s, self._order, out_sock, data, dest, stats))

    def _send_due(self, now: float) -> None:
        queue = self._queue
        while queue and queue[0][0] <= now:
            _, _, sock, data, dest, stats = heapq.heappop(queue)
            try:
                sock.sendto(data, dest)
                stats.sent += 1
            except OSError:  # nobody listening there (yet), or a full buffer
                stats.send_errors += 1

    def serve(self, duration_s: float | None = None) -> None:
        """Relay until :meth:`stop` (or ``duration_s`` wall seconds)."""
        end = None if duration_s is None else time.monotonic() + duration_s
        while not self._stop.is_set():
            now = time.monotonic()
            if end is not None and now >= end:
                return
            self._send_due(now)
            wait_s = 0.05 if not self._queue else min(0.05, max(0.0, self._queue[0][0] - now))
            for key, _ in self._selector.select(wait_s):
                link, from_near = key.data
                self._receive(link, from_near, time.monotonic())

    def stop(self) -> None:
        self._stop.set()

    def stats(self) -> dict[str, object]:
        """Counters per link and direction (``to_far``: listen side -> forward side)."""
        return {"model": {"loss": self.model.loss, "delay_ms": self.model.mean_delay_ms,
                          "jitter_ms": self.model.jitter_ms, "dist": self.model.dist},
                "links": [{"listen": list(link.listen.getsockname()), "forward": list(link.forward),
                           "to_far": link.to_far.as_dict(), "to_near": link.to_near.as_dict()}
                          for link in self.links]}

    def close(self) -> None:
        for link in self.links:
            for sock in (link.listen, link.far):
                with contextlib.suppress(KeyError, ValueError):
                    self._selector.unregister(sock)
                sock.close()
        self.links = []
        self._selector.close()

    def __enter__(self) -> LossyRelay:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def parse_address(text: str, what: str) -> Address:
    """``HOST:PORT`` -> (host, port); ValueError naming ``what``."""
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 <= int(port) < 65536:
        raise ValueError(f"{what}: expected HOST:PORT, got {text!r}")
    return host, int(port)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The relay's options (``python -m sitl_bridge.tools.relay`` and ``swarmsearch relay``)."""
    parser.add_argument("--listen", required=True, help="HOST:PORT of link 0's listening side (the server sends here)")
    parser.add_argument("--forward", required=True, help="HOST:PORT link 0 forwards to (the agent's udpin port)")
    parser.add_argument("--links", type=int, default=1, help="relay this many links on consecutive ports (1)")
    parser.add_argument("--loss", type=float, default=0.0, help="drop probability per datagram, 0..1 (0)")
    parser.add_argument("--jitter-ms", type=float, default=0.0, help="delay jitter, milliseconds (0)")
    parser.add_argument("--delay-ms", type=float, default=None, help="mean delay, milliseconds (default: jitter)")
    parser.add_argument("--dist", choices=DISTRIBUTIONS, default="uniform", help="jitter distribution (uniform)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the loss and delay draws (0)")
    parser.add_argument("--duration", type=float, default=None, help="stop after this many wall seconds")
    parser.add_argument("--stats-json", type=Path, default=None, help="write the counters here on exit")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m sitl_bridge.tools.relay", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(parser)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    return run(args)


def run(args: argparse.Namespace) -> int:
    """Relay until ``--duration`` passes or SIGINT/SIGTERM; 2 on bad options."""
    try:
        model = FaultModel(loss=args.loss, jitter_ms=args.jitter_ms, delay_ms=args.delay_ms, dist=args.dist)
        relay = LossyRelay(parse_address(args.listen, "--listen"), parse_address(args.forward, "--forward"),
                           model, args.seed, args.links)
    except (ValueError, OSError) as exc:
        print(f"relay: error: {exc}", file=sys.stderr)  # noqa: T201
        return 2
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: relay.stop())
    for link, addr in zip(relay.links, relay.listen_addresses, strict=True):
        print(f"relay: link {link.index} {addr[0]}:{addr[1]} -> {link.forward[0]}:{link.forward[1]} "  # noqa: T201
              f"loss {model.loss:g} delay {model.mean_delay_ms:g} ms jitter {model.jitter_ms:g} ms ({model.dist})",
              flush=True)
    try:
        relay.serve(args.duration)
    finally:
        stats = relay.stats()
        relay.close()
        if args.stats_json is not None:
            args.stats_json.write_text(json.dumps(stats, indent=2))
        log.info("relay stats: %s", json.dumps(stats))
    return 0


if __name__ == "__main__":
    sys.exit(main())
