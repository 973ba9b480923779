"""Free loopback ports for tests: the project's own picker (:mod:`sitl_bridge.swarm.ports`) for
TCP ports and blocks of consecutive UDP ports, and one free UDP port.

A port read back from a socket bound to port 0 is free the moment it is closed; another
process could take it before the test's peer binds it (milliseconds), so a test that cannot
bind fails loudly rather than silently.
"""

from __future__ import annotations

import socket

from sitl_bridge.swarm.ports import free_tcp_port, free_udp_block

__all__ = ["LOOPBACK", "free_tcp_port", "free_udp_block", "free_udp_port"]

LOOPBACK = "127.0.0.1"


def free_udp_port(host: str = LOOPBACK) -> int:
    """A UDP port on ``host`` that is free right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind((host, 0))
        return int(sock.getsockname()[1])
