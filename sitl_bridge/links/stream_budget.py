"""Telemetry streams that fit the link: what the pymavlink link asks the vehicle to send.

Over UDP or a fast serial line (USB at 460800 baud and up) the link asks for the dialect's
own streams (:attr:`~sitl_bridge.mavlink.dialects.Dialect.stream_rates_hz`; PX4 sends its SITL
defaults unasked). A slow serial line (a telemetry radio at 57600 carries 5760 bytes a second,
8N1) cannot carry PX4's 50 Hz position and attitude streams (about 10 kB/s), so below
:data:`FAST_SERIAL_BAUD` the link asks for :data:`SLOW_LINK_RATES_HZ` instead: position at
10 Hz (the agent decides at 2 Hz of simulated time), the rest slower, ATTITUDE_QUATERNION off.
:func:`downlink_bytes_per_s` estimates what a set of rates costs (MAVLink 2, unsigned).
"""

from __future__ import annotations

from collections.abc import Mapping

from pymavlink.dialects.v20 import common as mavlink

from sitl_bridge.mavlink.dialects import Dialect
from sitl_bridge.mavlink.urls import LinkUrl

#: At and above this baud rate a serial link counts as fast (USB).
FAST_SERIAL_BAUD = 460_800
#: MAVLink 2 header (10) and checksum (2) around each payload.
FRAME_OVERHEAD_BYTES = 12
_M = mavlink
#: The streams asked for on a slow link, msgid -> Hz (0: off).
SLOW_LINK_RATES_HZ: dict[int, float] = {
    _M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 10.0,
    _M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
    _M.MAVLINK_MSG_ID_ATTITUDE: 4.0,
    _M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 0.0,
    _M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 2.0,
    _M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    _M.MAVLINK_MSG_ID_GPS_RAW_INT: 1.0,
    _M.MAVLINK_MSG_ID_BATTERY_STATUS: 0.5,
}


def is_slow(url: LinkUrl) -> bool:
    """True for a serial link below :data:`FAST_SERIAL_BAUD`."""
    return url.is_serial and 0 < url.baud < FAST_SERIAL_BAUD


def stream_rates_hz(url: LinkUrl, dialect: Dialect) -> dict[int, float]:
    """msgid -> Hz to ask for with SET_MESSAGE_INTERVAL on ``url`` (0: ask for it to stop)."""
    return dict(SLOW_LINK_RATES_HZ) if is_slow(url) else dict(dialect.stream_rates_hz)


def interval_us(rate_hz: float) -> float:
    """SET_MESSAGE_INTERVAL's param2 for ``rate_hz``: microseconds, or -1 (stop) for 0 Hz."""
    return 1e6 / rate_hz if rate_hz > 0 else -1.0


def frame_bytes(msgid: int) -> int:
    """Bytes of one MAVLink 2 frame of ``msgid`` with its full payload (unsigned)."""
    return mavlink.mavlink_map[msgid].unpacker.size + FRAME_OVERHEAD_BYTES


def downlink_bytes_per_s(rates_hz: Mapping[int, float]) -> float:
    """Bytes a second the streams ``rates_hz`` (msgid -> Hz) cost on the wire (full payloads)."""
    return sum(rate_hz * frame_bytes(msgid) for msgid, rate_hz in rates_hz.items())
