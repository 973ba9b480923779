"""Connection URLs: both backends' forms from one parse, clear errors for bad ones."""

from __future__ import annotations

import pytest

from sitl_bridge.mavlink.urls import LinkUrlError, default_url, parse_link_url


@pytest.mark.parametrize(("url", "mavsdk", "pymavlink"), [
    ("udpin://0.0.0.0:14540", "udpin://0.0.0.0:14540", "udpin:0.0.0.0:14540"),
    ("udpin://:14541", "udpin://0.0.0.0:14541", "udpin:0.0.0.0:14541"),
    ("udpout://192.168.1.12:14550", "udpout://192.168.1.12:14550", "udpout:192.168.1.12:14550"),
    ("tcpout://localhost:5760", "tcpout://localhost:5760", "tcp:localhost:5760"),
    ("tcp://10.0.0.2:5760", "tcpout://10.0.0.2:5760", "tcp:10.0.0.2:5760"),
    ("tcpin://0.0.0.0:5761", "tcpin://0.0.0.0:5761", "tcpin:0.0.0.0:5761"),
    ("udp://0.0.0.0:14540", "udpin://0.0.0.0:14540", "udpin:0.0.0.0:14540"),
    ("serial:///dev/ttyUSB0:57600", "serial:///dev/ttyUSB0:57600", "/dev/ttyUSB0"),
    ("serial_flowcontrol:///dev/serial/by-id/usb-Cube:921600", "serial_flowcontrol:///dev/serial/by-id/usb-Cube:921600",
     "/dev/serial/by-id/usb-Cube"),
])
def test_url_maps_to_both_backends(url: str, mavsdk: str, pymavlink: str) -> None:
    parsed = parse_link_url(url)
    assert parsed.mavsdk_url() == mavsdk
    assert parsed.pymavlink_device() == pymavlink
    assert parse_link_url(parsed.mavsdk_url()) == parsed  # the canonical form parses back to itself


def test_serial_url_keeps_baud() -> None:
    parsed = parse_link_url("serial:///dev/ttyACM0:115200")
    assert parsed.is_serial and not parsed.is_udp
    assert (parsed.device, parsed.baud) == ("/dev/ttyACM0", 115200)


@pytest.mark.parametrize(("url", "needle"), [
    ("", "empty"),
    ("0.0.0.0:14540", "no scheme"),
    ("http://host:80", "unknown scheme 'http'"),
    ("udpin://0.0.0.0", "HOST:PORT"),
    ("udpin://0.0.0.0:", "HOST:PORT"),
    ("udpin://0.0.0.0:abc", "port 'abc' is not a number"),
    ("udpin://0.0.0.0:0", "outside 1..65535"),
    ("udpin://0.0.0.0:70000", "outside 1..65535"),
    ("udpout://0.0.0.0:14550", "0.0.0.0 can only be listened on"),
    ("udpout://:14550", "needs a destination host"),
    ("tcpout://bad host:5760", "not an IPv4 address or host name"),
    ("udpin://0.0.0.0:14540/path", "HOST:PORT and nothing else"),
    ("serial://ttyUSB0:57600", "starts with /"),
    ("serial:///dev/ttyUSB0", "baud rate is missing"),
    ("serial:///dev/ttyUSB0:fast", "'fast' is not a positive whole number"),
    ("serial:///dev/ttyUSB0:0", "not a positive whole number"),
])
def test_bad_url_names_the_problem(url: str, needle: str) -> None:
    with pytest.raises(LinkUrlError) as info:
        parse_link_url(url)
    assert needle in str(info.value)


def test_default_url_follows_px4_sitl_ports() -> None:
    assert default_url(0) == "udpin://0.0.0.0:14540"
    assert default_url(3) == "udpin://0.0.0.0:14543"
    assert default_url(2, base_port=15000) == "udpin://0.0.0.0:15002"
    with pytest.raises(LinkUrlError, match="must be >= 0"):
        default_url(-1)
    with pytest.raises(LinkUrlError, match=r"outside 1\.\.65535"):
        default_url(10, base_port=65530)
