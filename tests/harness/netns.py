"""Network namespaces as hosts on one machine, for tests that cut links (needs root and ``ip``).

:func:`netns_unavailable` says why namespaces cannot be made here (the test then skips);
:class:`Hosts` makes a ``hub`` namespace and one namespace per host, each host joined to the
hub by named veth pairs in private /30s that exist only inside these namespaces, and deletes
them all on close. :meth:`Hosts.set_link` takes one pair down or up: a partition of that link.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import uuid
from dataclasses import dataclass, field


def ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, timeout=20)


def netns_unavailable() -> str | None:
    """Why namespaces cannot be made here, or None when they can."""
    if os.geteuid() != 0:
        return "network namespaces need root (ip netns add)"
    if shutil.which("ip") is None:
        return "the ip command (iproute2) is not installed"
    probe = f"ssprobe-{uuid.uuid4().hex[:6]}"
    try:
        ip("netns", "add", probe)
    except subprocess.CalledProcessError as exc:
        return f"ip netns add fails here: {exc.stderr.decode().strip()}"
    ip("netns", "del", probe)
    return None


@dataclass
class Hosts:
    """``links``: (host, link name, hub address, host address) per veth pair, /30 each."""

    links: list[tuple[str, str, str, str]]
    names: dict[str, str] = field(default_factory=dict)

    def open(self) -> Hosts:
        tag = uuid.uuid4().hex[:6]
        for role in ("hub", *dict.fromkeys(h for h, *_ in self.links)):
            self.names[role] = f"ss{tag}-{role}"
            ip("netns", "add", self.names[role])
            ip("-n", self.names[role], "link", "set", "lo", "up")
        for host, link, hub_addr, host_addr in self.links:
            ip("-n", self.names["hub"], "link", "add", f"h-{link}", "type", "veth", "peer", "name", link,
               "netns", self.names[host])
            ip("-n", self.names["hub"], "addr", "add", f"{hub_addr}/30", "dev", f"h-{link}")
            ip("-n", self.names[host], "addr", "add", f"{host_addr}/30", "dev", link)
            ip("-n", self.names["hub"], "link", "set", f"h-{link}", "up")
            ip("-n", self.names[host], "link", "set", link, "up")
        return self

    def set_link(self, host: str, link: str, up: bool) -> None:
        """Take ``link`` of ``host`` down (a partition: both ends stop carrying) or up again."""
        ip("-n", self.names[host], "link", "set", link, "up" if up else "down")

    def run_in(self, role: str, argv: list[str]) -> list[str]:
        return ["ip", "netns", "exec", self.names[role], *argv]

    def close(self) -> None:
        for name in self.names.values():
            subprocess.run(["ip", "netns", "del", name], check=False, capture_output=True, timeout=20)
