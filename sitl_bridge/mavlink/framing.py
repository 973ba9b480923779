"""Split a UDP datagram into MAVLink frames and decode them with pymavlink, counting rejects.

Each datagram is parsed on its own, so a truncated frame or one that lies about its length
can never swallow the good frames of the next datagram. Inside a datagram, a frame that
fails is counted by kind and scanning resumes one byte after its start (as pymavlink's
robust parser does), so a good frame hidden behind a bad one is still found.

Reject kinds (keys of :class:`RejectCounters`):
``garbage_bytes`` (bytes outside any frame), ``truncated`` (frame runs past the datagram),
``bad_length`` (length field impossible for the message), ``bad_crc``, ``unknown_msgid``,
``bad_flags`` (unknown incompat flags), ``malformed`` (anything else pymavlink refuses).
With a :class:`~sitl_bridge.mavlink.signing_session.SigningSession` (MAVLink 2 signing), also
``unsigned``, ``bad_signature``, ``replay`` and ``stale_timestamp``. The autopilot adds
``invalid_value`` (NaN, infinite or out-of-range fields) and
``handler_error``.
"""

from __future__ import annotations

import logging
from collections import Counter
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import common as mavlink

if TYPE_CHECKING:
    from sitl_bridge.mavlink.signing_session import SigningSession

log = logging.getLogger(__name__)

_V1, _V2 = 0xFE, 0xFD
_HEADER_V1, _HEADER_V2 = 6, 10
_SIGNATURE_LEN = 13
_IFLAG_SIGNED = 0x01


class RejectCounters(Counter):
    """Counts of rejected input by kind; ``total()`` sums them."""

    def summary(self) -> str:
        return ", ".join(f"{kind}={count}" for kind, count in sorted(self.items()) if count) or "none"


def _classify(error: str) -> str:
    text = error.lower()
    if "crc" in text:
        return "bad_crc"
    if "length" in text:
        return "bad_length"
    if "signature" in text:
        return "bad_signature"
    return "malformed"


class FrameDecoder:
    """Decodes datagrams into pymavlink messages; one per link (it keeps no stream state
    other than the signing session's, which it may share with other decoders)."""

    def __init__(self, signing: SigningSession | None = None) -> None:
        self._mav = mavlink.MAVLink(None)
        self._mav.robust_parsing = True
        self.signing = signing
        if signing is not None:
            signing.attach(self._mav)
        self.rejects = RejectCounters()
        self.frames_ok = 0

    def decode(self, data: bytes) -> list[mavlink.MAVLink_message]:
        """All good messages in ``data``, in order; every reject is counted. Bytes skipped
        while resynchronising after a rejected frame are not counted again as garbage."""
        out: list[mavlink.MAVLink_message] = []
        pos, end, resync = 0, len(data), False
        while pos < end:
            if data[pos] not in (_V2, _V1):
                start = pos
                while pos < end and data[pos] not in (_V2, _V1):
                    pos += 1
                if not resync:
                    self.rejects["garbage_bytes"] += pos - start
                continue
            frame_len = self._frame_length(data, pos)
            if frame_len is None or pos + frame_len > end:
                if not resync:
                    self.rejects["truncated"] += 1
                pos, resync = pos + 1, True
                continue
            msg = self._decode_frame(data[pos:pos + frame_len], count=not resync)
            if msg is None:
                pos, resync = pos + 1, True
                continue
            out.append(msg)
            pos, resync = pos + frame_len, False
        return out

    @staticmethod
    def _frame_length(data: bytes, pos: int) -> int | None:
        if data[pos] == _V2:
            if pos + 3 > len(data):
                return None
            signed = data[pos + 2] & _IFLAG_SIGNED
            return _HEADER_V2 + data[pos + 1] + 2 + (_SIGNATURE_LEN if signed else 0)
        if pos + 2 > len(data):
            return None
        return _HEADER_V1 + data[pos + 1] + 2

    def _decode_frame(self, frame: bytes, count: bool = True) -> mavlink.MAVLink_message | None:
        """The message in one complete frame, or None (rejects counted when ``count``)."""
        rejects = self.rejects if count else RejectCounters()
        if frame[0] == _V2 and frame[2] & ~_IFLAG_SIGNED:
            rejects["bad_flags"] += 1
            return None
        try:
            msg = self._mav.decode(bytearray(frame))
        except mavlink.MAVError as exc:
            reason = self.signing.take_refusal() if self.signing is not None else None
            rejects[reason or _classify(str(exc))] += 1
            return None
        except Exception:  # pymavlink raising something unexpected on hostile input
            log.debug("pymavlink decode failed", exc_info=True)
            rejects["malformed"] += 1
            return None
        if isinstance(msg, mavlink.MAVLink_unknown) or msg.get_type() == "BAD_DATA":
            rejects["unknown_msgid"] += 1
            return None
        msgtype = mavlink.mavlink_map[msg.get_msgId()]
        payload_len = frame[1]
        wire_len = msgtype.unpacker.size
        if payload_len > wire_len:
            rejects["bad_length"] += 1
            return None
        self.frames_ok += 1
        return msg
