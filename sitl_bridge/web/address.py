"""Where the page is served by default (a module of its own: the CLI reads it at start-up
without loading the server and asyncio)."""

from __future__ import annotations

#: loopback: the page shows the swarm's ground truth, which nobody outside the machine needs
DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
