"""MAVLink 2 framing of a ready payload, for the 50 Hz streams of many vehicles.

pymavlink builds a message object, a header object and a CRC object per frame; for
thousands of frames a second this module frames a payload packed elsewhere (numpy records
with pymavlink's own struct layout) with pymavlink's CRC extra and the same CRC-16/MCRF4XX
(``fastcrc``, which pymavlink itself uses when present). The output is byte for byte what
``msg.pack(mav)`` gives (tested), unsigned, with MAVLink 2's trailing-zero truncation.
"""

from __future__ import annotations

import struct
from typing import TYPE_CHECKING

from pymavlink.generator.mavcrc import x25crc

if TYPE_CHECKING:
    from pymavlink.dialects.v20.common import MAVLink_message

try:
    from fastcrc import crc16 as _fastcrc16

    def _crc(data: bytes) -> int:
        return _fastcrc16.mcrf4xx(data, 0xFFFF)
except ImportError:  # pragma: no cover - pymavlink's pure-Python CRC
    def _crc(data: bytes) -> int:
        return x25crc(data).crc

_HEADER = struct.Struct("<BBBBBBBHB")
_CRC = struct.Struct("<H")


def frame_v2(cls: type[MAVLink_message], payload: bytes, seq: int, sysid: int, compid: int) -> bytes:
    """A MAVLink 2 frame of message class ``cls`` (pymavlink) with ``payload`` (its full
    wire-order struct bytes), sequence ``seq``, from ``sysid``/``compid``."""
    body = payload.rstrip(b"\x00") or payload[:1]
    msgid = cls.id
    header = _HEADER.pack(0xFD, len(body), 0, 0, seq, sysid, compid, msgid & 0xFFFF, msgid >> 16)
    crc = _crc(header[1:] + body + bytes((cls.crc_extra,)))
    return header + body + _CRC.pack(crc)
