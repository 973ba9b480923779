"""Autopilot connection URLs, parsed once and validated, for both link backends.

The accepted forms are MAVSDK's (``mavsdk`` 4.x ``CliArg``):

====================================  ==================================================
``udpin://HOST:PORT``                 listen on HOST:PORT; the vehicle sends first (PX4 SITL
                                      instance i sends to 14540+i: ``udpin://0.0.0.0:14540``)
``udpout://HOST:PORT``                send to HOST:PORT (HOST may not be 0.0.0.0)
``tcpin://HOST:PORT``                 listen for one TCP connection
``tcpout://HOST:PORT``                connect to a TCP server (``tcp://`` is the old spelling)
``serial:///dev/ttyUSB0:57600``       serial device and baud rate (hardware in the loop)
``serial_flowcontrol:///dev/ttyACM0:921600``  the same with RTS/CTS flow control
====================================  ==================================================

``udp://HOST:PORT`` (MAVSDK's deprecated spelling of ``udpin``) is accepted and rewritten.
:meth:`LinkUrl.mavsdk_url` gives the URL for ``Mavsdk.add_any_connection`` and
:meth:`LinkUrl.pymavlink_device` the device string for ``mavutil.mavlink_connection``.
"""

from __future__ import annotations

import logging
import re
from dataclasses import dataclass

log = logging.getLogger(__name__)

#: PX4 SITL convention: instance i sends its API link to UDP 14540 + i.
DEFAULT_BASE_PORT = 14540

NETWORK_SCHEMES = ("udpin", "udpout", "tcpin", "tcpout")
SERIAL_SCHEMES = ("serial", "serial_flowcontrol")
_ALIASES = {"udp": "udpin", "tcp": "tcpout"}

_HOST_RE = re.compile(r"[A-Za-z0-9]([A-Za-z0-9.\-]{0,251}[A-Za-z0-9])?")
_SERIAL_RE = re.compile(r"(?P<device>/[^:\s]+|COM[0-9]+)(?::(?P<baud>[^:]*))?")


class LinkUrlError(ValueError):
    """A connection URL that cannot be used; the message names the URL and what is wrong."""


@dataclass(frozen=True)
class LinkUrl:
    """One validated connection: a network endpoint (host, port) or a serial device (baud)."""

    scheme: str
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 0

    @property
    def is_serial(self) -> bool:
        return self.scheme in SERIAL_SCHEMES

    @property
    def is_udp(self) -> bool:
        return self.scheme in ("udpin", "udpout")

    def mavsdk_url(self) -> str:
        """The URL in the form ``Mavsdk.add_any_connection`` takes."""
        if self.is_serial:
            return f"{self.scheme}://{self.device}:{self.baud}"
        return f"{self.scheme}://{self.host}:{self.port}"

    def pymavlink_device(self) -> str:
        """The device string for ``mavutil.mavlink_connection`` (pass :attr:`baud` too)."""
        if self.is_serial:
            return self.device
        prefix = {"udpin": "udpin", "udpout": "udpout", "tcpin": "tcpin", "tcpout": "tcp"}[self.scheme]
        return f"{prefix}:{self.host}:{self.port}"

    def __str__(self) -> str:
        return self.mavsdk_url()


def default_url(uav_index: int, base_port: int = DEFAULT_BASE_PORT) -> str:
    """``udpin://0.0.0.0:(base_port + uav_index)``, the PX4 SITL API port of vehicle ``uav_index``."""
    if uav_index < 0:
        raise LinkUrlError(f"UAV index must be >= 0, got {uav_index}")
    port = base_port + uav_index
    if not 1 <= port <= 65535:
        raise LinkUrlError(f"port {base_port} + {uav_index} = {port} is outside 1..65535")
    return f"udpin://0.0.0.0:{port}"


def parse_link_url(url: str) -> LinkUrl:
    """Parse and validate ``url``; raises :class:`LinkUrlError` naming the problem."""
    if not isinstance(url, str) or not url.strip():
        raise LinkUrlError("connection URL is empty (expected e.g. udpin://0.0.0.0:14540)")
    text = url.strip()
    scheme, sep, rest = text.partition("://")
    if not sep:
        raise LinkUrlError(f"connection URL {url!r} has no scheme (expected e.g. udpin://0.0.0.0:14540, "
                           "tcpout://HOST:PORT or serial:///dev/ttyUSB0:57600)")
    scheme = scheme.lower()
    if scheme in _ALIASES:
        log.warning("connection URL %s: %s:// is deprecated, using %s://", url, scheme, _ALIASES[scheme])
        scheme = _ALIASES[scheme]
    if scheme in SERIAL_SCHEMES:
        return _parse_serial(url, scheme, rest)
    if scheme in NETWORK_SCHEMES:
        return _parse_network(url, scheme, rest)
    known = ", ".join(f"{s}://" for s in (*NETWORK_SCHEMES, *SERIAL_SCHEMES))
    raise LinkUrlError(f"connection URL {url!r}: unknown scheme {scheme!r} (known: {known})")


def _parse_port(url: str, text: str) -> int:
    if not text.isdigit():
        raise LinkUrlError(f"connection URL {url!r}: port {text!r} is not a number")
    port = int(text)
    if not 1 <= port <= 65535:
        raise LinkUrlError(f"connection URL {url!r}: port {port} is outside 1..65535")
    return port


def _parse_network(url: str, scheme: str, rest: str) -> LinkUrl:
    host, sep, port_text = rest.rpartition(":")
    if not sep or not port_text:
        raise LinkUrlError(f"connection URL {url!r}: expected {scheme}://HOST:PORT")
    if "/" in rest or "?" in rest:
        raise LinkUrlError(f"connection URL {url!r}: a {scheme} URL takes HOST:PORT and nothing else")
    if not host:
        if scheme in ("udpin", "tcpin"):
            host = "0.0.0.0"
        else:
            raise LinkUrlError(f"connection URL {url!r}: {scheme} needs a destination host")
    if not _HOST_RE.fullmatch(host):
        raise LinkUrlError(f"connection URL {url!r}: host {host!r} is not an IPv4 address or host name")
    if scheme in ("udpout", "tcpout") and host == "0.0.0.0":
        raise LinkUrlError(f"connection URL {url!r}: 0.0.0.0 can only be listened on; "
                           f"{scheme} needs the vehicle's address (e.g. 127.0.0.1)")
    return LinkUrl(scheme=scheme, host=host, port=_parse_port(url, port_text))


def _parse_serial(url: str, scheme: str, rest: str) -> LinkUrl:
    match = _SERIAL_RE.fullmatch(rest)
    if match is None:
        raise LinkUrlError(f"connection URL {url!r}: expected {scheme}:///dev/DEVICE:BAUD "
                           "(the device path starts with /)")
    baud_text = match.group("baud")
    if baud_text is None or baud_text == "":
        raise LinkUrlError(f"connection URL {url!r}: the baud rate is missing (e.g. {scheme}://"
                           f"{match.group('device')}:57600)")
    if not baud_text.isdigit() or int(baud_text) <= 0:
        raise LinkUrlError(f"connection URL {url!r}: baud rate {baud_text!r} is not a positive whole number")
    return LinkUrl(scheme=scheme, device=match.group("device"), baud=int(baud_text))
