"""Telemetry streams: which message goes out when, at PX4 SITL's rates unless a client asks
otherwise with SET_MESSAGE_INTERVAL.

Times are simulated seconds. Default rates (Hz): position and attitude (GLOBAL_POSITION_INT,
LOCAL_POSITION_NED, ATTITUDE, ATTITUDE_QUATERNION) 50; SYS_STATUS, EXTENDED_SYS_STATE,
GPS_RAW_INT 5; HEARTBEAT, HOME_POSITION, BATTERY_STATUS, SYSTEM_TIME 1; GPS_GLOBAL_ORIGIN 0.1
(ours; PX4 also answers SET_GPS_GLOBAL_ORIGIN with it). VFR_HUD is available but off until asked
for. Message building lives in :mod:`.encoders`.

On a link with a data rate (a serial line: :meth:`StreamSchedule.limit_data_rate`) the streams
are thinned as PX4's MAVLink module thins them (``src/modules/mavlink/mavlink_main.cpp``): the
instance's data rate is half the line's bytes (``_datarate = _baudrate / 20``), and
``Mavlink::update_rate_mult`` divides every stream's interval but the constant-rate ones
(HEARTBEAT) by ``min(1, (datarate - const_rate) / rate)`` (no flow control on the line), where
``const_rate`` and ``rate`` are the bytes per second the constant and the other streams would
take at their set intervals; never below MAVLINK_MIN_MULTIPLIER (0.0005). Frame sizes are the
MAVLink 2 frames' largest (header, full payload, checksum).
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as mavlink

HEARTBEAT = mavlink.MAVLINK_MSG_ID_HEARTBEAT
SYS_STATUS = mavlink.MAVLINK_MSG_ID_SYS_STATUS
SYSTEM_TIME = mavlink.MAVLINK_MSG_ID_SYSTEM_TIME
GPS_RAW_INT = mavlink.MAVLINK_MSG_ID_GPS_RAW_INT
ATTITUDE = mavlink.MAVLINK_MSG_ID_ATTITUDE
ATTITUDE_QUATERNION = mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION
LOCAL_POSITION_NED = mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED
GLOBAL_POSITION_INT = mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
VFR_HUD = mavlink.MAVLINK_MSG_ID_VFR_HUD
BATTERY_STATUS = mavlink.MAVLINK_MSG_ID_BATTERY_STATUS
HOME_POSITION = mavlink.MAVLINK_MSG_ID_HOME_POSITION
EXTENDED_SYS_STATE = mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE
GPS_GLOBAL_ORIGIN = mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN

#: msgid -> default rate in Hz (0: available, off by default).
DEFAULT_RATES_HZ: dict[int, float] = {
    GLOBAL_POSITION_INT: 50.0,
    LOCAL_POSITION_NED: 50.0,
    ATTITUDE: 50.0,
    ATTITUDE_QUATERNION: 50.0,
    SYS_STATUS: 5.0,
    EXTENDED_SYS_STATE: 5.0,
    GPS_RAW_INT: 5.0,
    HEARTBEAT: 1.0,
    HOME_POSITION: 1.0,
    BATTERY_STATUS: 1.0,
    SYSTEM_TIME: 1.0,
    GPS_GLOBAL_ORIGIN: 0.1,
    VFR_HUD: 0.0,
}

#: Fastest interval a client may ask for, s (PX4 caps streams too).
MIN_INTERVAL_S = 0.001
#: PX4's MAVLINK_MIN_MULTIPLIER (``src/modules/mavlink/mavlink_main.h``): the rate multiplier's floor.
MIN_RATE_MULTIPLIER = 0.0005
#: Streams PX4 sends at their set rate whatever the link (``const_rate()``: HEARTBEAT).
CONSTANT_RATE = frozenset({HEARTBEAT})
#: MAVLink 2 framing around a payload: 10 header bytes and 2 checksum bytes.
_FRAME_OVERHEAD_BYTES = 12


def frame_bytes(msgid: int) -> int:
    """Bytes of message ``msgid``'s largest MAVLink 2 frame (unsigned)."""
    return mavlink.mavlink_map[msgid].unpacker.size + _FRAME_OVERHEAD_BYTES


class StreamSchedule:
    """Per-vehicle stream intervals and due times.

    ``heartbeat_interval_s`` overrides the HEARTBEAT interval (the server shortens it in
    simulated time when running slower than real time, so clients still see one per
    wall-clock second). :meth:`limit_data_rate` thins the streams to a link's data rate (module
    docstring); ``scales_to_data_rate`` False (a firmware that does not) makes it a no-op.
    """

    #: PX4 scales its streams to the link (``Mavlink::update_rate_mult``).
    scales_to_data_rate = True

    def __init__(self, heartbeat_interval_s: float = 1.0, start_s: float = 0.0) -> None:
        self._default_s = {msgid: (1.0 / hz if hz > 0 else None) for msgid, hz in DEFAULT_RATES_HZ.items()}
        self._default_s[HEARTBEAT] = heartbeat_interval_s
        self.interval_s: dict[int, float | None] = dict(self._default_s)
        self._next_s: dict[int, float] = dict.fromkeys(self.interval_s, start_s)
        self._order = list(self.interval_s)
        #: the link's data rate, bytes per simulated second (None: unlimited)
        self.data_rate_bytes_per_s: float | None = None
        self.rate_mult = 1.0

    def limit_data_rate(self, bytes_per_s: float | None) -> None:
        """Thin the streams to ``bytes_per_s`` (bytes per simulated second; None: no limit)."""
        if not self.scales_to_data_rate:
            return
        self.data_rate_bytes_per_s = bytes_per_s
        self._update_rate_mult()

    def _update_rate_mult(self) -> None:
        """``Mavlink::update_rate_mult`` (module docstring) over the set intervals."""
        if self.data_rate_bytes_per_s is None:
            self.rate_mult = 1.0
            return
        const_rate = rate = 0.0
        for msgid, interval in self.interval_s.items():
            if interval is None:
                continue
            if msgid in CONSTANT_RATE:
                const_rate += frame_bytes(msgid) / interval
            else:
                rate += frame_bytes(msgid) / interval
        mult = 1.0 if rate <= 0 else min(1.0, (self.data_rate_bytes_per_s - const_rate) / rate)
        self.rate_mult = max(mult, MIN_RATE_MULTIPLIER)

    def effective_interval_s(self, msgid: int) -> float | None:
        """The interval ``msgid`` goes out at: its set interval, divided by the rate multiplier
        unless it is a constant-rate stream; None when off."""
        interval = self.interval_s.get(msgid)
        if interval is None or msgid in CONSTANT_RATE:
            return interval
        return interval / self.rate_mult

    def reset(self, now_s: float) -> None:
        """Back to the default rates (a reboot)."""
        self.interval_s = dict(self._default_s)
        self._next_s = dict.fromkeys(self.interval_s, now_s)
        self._update_rate_mult()

    def streamable(self, msgid: int) -> bool:
        return msgid in self.interval_s

    def set_interval_us(self, msgid: int, interval_us: float, now_s: float) -> bool:
        """SET_MESSAGE_INTERVAL semantics: -1 off, 0 default, >0 microseconds.
        Returns False if the message is not streamable or the value is invalid. HEARTBEAT
        keeps its rate: a link without heartbeats is a lost link to every client."""
        if msgid not in self.interval_s or msgid == HEARTBEAT or not math.isfinite(interval_us):
            return False
        if interval_us == -1:
            self.interval_s[msgid] = None
        elif interval_us == 0:
            self.interval_s[msgid] = self._default_s[msgid]
        elif 0 < interval_us < 1e10:
            self.interval_s[msgid] = max(interval_us * 1e-6, MIN_INTERVAL_S)
        else:
            return False
        self._next_s[msgid] = now_s
        self._update_rate_mult()
        return True

    def interval_us(self, msgid: int) -> int:
        """MESSAGE_INTERVAL semantics: -1 off (or unknown), else microseconds."""
        interval = self.interval_s.get(msgid)
        return -1 if interval is None else round(interval * 1e6)

    def due(self, now_s: float) -> list[int]:
        """Message ids due at ``now_s``; advances their schedule."""
        out = []
        next_s, interval_s, mult = self._next_s, self.interval_s, self.rate_mult
        for msgid in self._order:
            interval = interval_s[msgid]
            if interval is None or now_s < next_s[msgid] - 1e-6:
                continue
            if mult != 1.0 and msgid not in CONSTANT_RATE:
                interval /= mult
            out.append(msgid)
            nxt = next_s[msgid] + interval
            next_s[msgid] = nxt if nxt > now_s else now_s + interval
        return out
