"""UDP links of a simulated vehicle, as PX4 SITL's ``mavlink start -u LOCAL -o REMOTE``: the
socket is bound to its own local port and sends to ``127.0.0.1:REMOTE``; a peer that talks
to it (a valid frame) is answered too, for as long as it was heard in the last
:data:`PEER_TIMEOUT_S` seconds (MAVSDK forgets silent peers after the same 10 s).

Unlike PX4, which swaps REMOTE for the last peer it heard, the configured remote keeps
getting everything: a stray or hostile sender can never take a vehicle's link away from
the client listening on 14540+i.

PX4 SITL instance i binds 14580+i for its API link and sends to 14540+i (a client listens
there with ``udpin://0.0.0.0:14540+i``); its GCS link binds 18570+i and sends to 14550.
"""

from __future__ import annotations

import errno
import logging
import socket

log = logging.getLogger(__name__)

#: Largest datagram sent: MAVSDK reads 2048-byte datagrams; stay well below.
MAX_DATAGRAM_BYTES = 1400
#: A peer not heard for this long (wall seconds) is no longer sent to.
PEER_TIMEOUT_S = 10.0


class UdpLink:
    """One non-blocking UDP socket with a current peer address."""

    def __init__(self, name: str, bind: tuple[str, int], remote: tuple[str, int]) -> None:
        self.name = name
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 20)
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
            self.sock.bind(bind)
        except OSError:
            self.sock.close()
            raise
        self.sock.setblocking(False)
        self.default_remote = remote
        self._peers: dict[tuple[str, int], float] = {}
        self.targets: list[tuple[str, int]] = [remote]
        self.datagrams_sent = 0
        self.send_errors = 0
        self.datagrams_received = 0

    @property
    def local_address(self) -> tuple[str, int]:
        return self.sock.getsockname()

    def fileno(self) -> int:
        return self.sock.fileno()

    def note_peer(self, addr: tuple[str, int], now_s: float) -> None:
        """``addr`` sent a valid frame at wall time ``now_s``: answer it from now on."""
        if addr not in self._peers and addr != self.default_remote:
            log.info("%s: new peer %s:%d", self.name, *addr)
            self._peers[addr] = now_s
            self.targets.append(addr)
        elif addr in self._peers:
            self._peers[addr] = now_s

    def expire_peers(self, now_s: float) -> None:
        """Forget peers silent for more than PEER_TIMEOUT_S."""
        stale = [a for a, t in self._peers.items() if now_s - t > PEER_TIMEOUT_S]
        for addr in stale:
            del self._peers[addr]
            self.targets.remove(addr)

    def send(self, data: bytes | bytearray) -> None:
        """Send one datagram to every target; errors (nobody listening, full buffer) are counted."""
        for target in self.targets:
            try:
                self.sock.sendto(data, target)
                self.datagrams_sent += 1
            except OSError as exc:
                self.send_errors += 1
                if exc.errno not in (errno.ECONNREFUSED, errno.EAGAIN, errno.ENOBUFS):
                    log.debug("%s: sendto %s failed: %s", self.name, target, exc)

    def receive(self, max_datagrams: int = 256) -> list[tuple[bytes, tuple[str, int]]]:
        """Whatever datagrams are waiting (at most ``max_datagrams``), without blocking."""
        out = []
        for _ in range(max_datagrams):
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as exc:  # ICMP errors surface here on some systems
                log.debug("%s: recvfrom failed: %s", self.name, exc)
                continue
            self.datagrams_received += 1
            out.append((data, addr))
        return out

    def close(self) -> None:
        self.sock.close()
