"""UDP links of a simulated vehicle, the way PX4 SITL's ``mavlink start -u LOCAL -o REMOTE``
behaves: the socket is bound to its own local port and sends to ``127.0.0.1:REMOTE`` until
a peer talks to it; from then on it answers the address it last heard a valid frame from.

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
        self.peer = remote
        self.datagrams_sent = 0
        self.send_errors = 0
        self.datagrams_received = 0

    @property
    def local_address(self) -> tuple[str, int]:
        return self.sock.getsockname()

    def fileno(self) -> int:
        return self.sock.fileno()

    def send(self, data: bytes | bytearray) -> None:
        """Send one datagram to the peer; errors (nobody listening, full buffer) are counted."""
        try:
            self.sock.sendto(data, self.peer)
            self.datagrams_sent += 1
        except OSError as exc:
            self.send_errors += 1
            if exc.errno not in (errno.ECONNREFUSED, errno.EAGAIN, errno.ENOBUFS):
                log.debug("%s: sendto %s failed: %s", self.name, self.peer, exc)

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
