"""Free ports on this machine for a swarm run (UDP for MAVLink, TCP for the zenoh hub).

The OS hands out a free port when a socket binds port 0; we read it back and close the
socket, so another process could take it before the child that needs it binds it. The
window is milliseconds; the launcher retries the zenoh hub, and a child that cannot bind
fails loudly (its log says so) rather than silently.
"""

from __future__ import annotations

import random
import socket

#: Ports tried for a contiguous UDP block lie in [LOW, HIGH): above the PX4 SITL ports and
#: below Linux's default ephemeral range (32768-60999), so the OS does not hand them out.
UDP_BLOCK_LOW, UDP_BLOCK_HIGH = 20000, 32000


def free_tcp_port(host: str = "127.0.0.1") -> int:
    """A TCP port that was free on ``host`` a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind((host, 0))
        return int(sock.getsockname()[1])


def _udp_free(port: int, host: str) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        try:
            sock.bind((host, port))
        except OSError:
            return False
    return True


def free_udp_block(count: int, host: str = "0.0.0.0", rng: random.Random | None = None,
                   attempts: int = 200) -> int:
    """The first port of ``count`` consecutive UDP ports that are all free on ``host``.

    Raises OSError when ``attempts`` random bases in [UDP_BLOCK_LOW, UDP_BLOCK_HIGH) fail.
    """
    if not 1 <= count <= 1000:
        raise ValueError(f"count must be in [1, 1000], got {count}")
    pick = rng or random.Random()
    for _ in range(attempts):
        base = pick.randrange(UDP_BLOCK_LOW, UDP_BLOCK_HIGH - count)
        if all(_udp_free(base + i, host) for i in range(count)):
            return base
    raise OSError(f"no block of {count} free UDP ports found in {UDP_BLOCK_LOW}-{UDP_BLOCK_HIGH}")
