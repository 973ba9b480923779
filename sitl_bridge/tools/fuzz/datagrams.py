"""Seeded malformed MAVLink datagrams, by class, built from real frames packed by pymavlink.

Classes (:data:`CLASSES`):

- ``random_bytes``: 1-400 random bytes, a third of them starting with a frame marker;
- ``truncated``: a valid frame cut short (1 byte up to its length minus one);
- ``wrong_length``: a valid frame whose length field lies (0 among the lies), or whose payload
  is re-sized to a wrong length *with* a valid CRC (0 bytes, or longer than the message), or
  an empty datagram;
- ``bad_crc``: a valid frame with its checksum changed;
- ``unknown_msgid``: a well-formed MAVLink 2 (or 1) frame of a message id the dialect lacks;
- ``valid_crc_mutation``: a message the target handles, its payload mutated (random bytes,
  NaN, infinities, extreme integers, random ids and commands) and re-packed by pymavlink with
  the message's CRC_EXTRA, so it passes the parser and reaches the handlers;
- ``mixed``: 2-5 of the above in one datagram, good frames among them.

A vehicle target (``sitl``) gets ground-station messages addressed to its system id; an
agent target gets the messages a vehicle sends (as system ``target_sysid``). Everything is a
function of the ``numpy.random.Generator`` passed in.
"""

from __future__ import annotations

import math
import re
import struct
from collections.abc import Callable
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

CLASSES = ("random_bytes", "truncated", "wrong_length", "bad_crc", "unknown_msgid", "valid_crc_mutation", "mixed")
TARGETS = ("sitl", "agent")
GCS_SYSID, GCS_COMPID = 245, 190

_SPECIAL_FLOATS = (math.nan, math.inf, -math.inf, 0.0, -0.0, 1e38, -1e38, 1e-45, 3.4028235e38)
_FIELD_RE = re.compile(r"(\d*)([a-zA-Z?])")
#: MAV_CMD values the mutator picks from: those the simulator handles, one it does not, and the ends.
_COMMANDS = (mavlink.MAV_CMD_COMPONENT_ARM_DISARM, mavlink.MAV_CMD_NAV_TAKEOFF, mavlink.MAV_CMD_NAV_LAND,
             mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_CMD_DO_REPOSITION,
             mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAV_CMD_REQUEST_MESSAGE,
             mavlink.MAV_CMD_REQUEST_PROTOCOL_VERSION, mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
             mavlink.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, mavlink.MAV_CMD_NAV_LOITER_UNLIM, 0, 65535)
#: Message types, as pymavlink classes, that each target's handlers take.
_SITL_TYPES = (mavlink.MAVLink_heartbeat_message, mavlink.MAVLink_command_long_message,
               mavlink.MAVLink_command_int_message, mavlink.MAVLink_set_position_target_local_ned_message,
               mavlink.MAVLink_set_mode_message, mavlink.MAVLink_param_request_list_message,
               mavlink.MAVLink_param_request_read_message, mavlink.MAVLink_param_set_message,
               mavlink.MAVLink_mission_request_list_message, mavlink.MAVLink_mission_count_message,
               mavlink.MAVLink_mission_clear_all_message, mavlink.MAVLink_mission_request_int_message,
               mavlink.MAVLink_timesync_message, mavlink.MAVLink_ping_message)
#: GLOBAL_POSITION_INT is left out on purpose: the agent's telemetry rate is measured on it.
_AGENT_TYPES = (mavlink.MAVLink_heartbeat_message, mavlink.MAVLink_local_position_ned_message,
                mavlink.MAVLink_attitude_message, mavlink.MAVLink_extended_sys_state_message,
                mavlink.MAVLink_sys_status_message, mavlink.MAVLink_home_position_message,
                mavlink.MAVLink_command_ack_message, mavlink.MAVLink_param_value_message,
                mavlink.MAVLink_statustext_message)


def _layout(cls: type[mavlink.MAVLink_message]) -> list[tuple[int, str, int]]:
    """(byte offset, struct code, count) of each field of ``cls``'s wire payload."""
    fields, offset = [], 0
    for count_text, code in _FIELD_RE.findall(cls.unpacker.format.lstrip("<")):
        count = int(count_text or 1)
        size = struct.calcsize("<" + (f"{count}s" if code == "s" else code * count))
        fields.append((offset, code, count))
        offset += size
    return fields


class DatagramFactory:
    """Makes the datagrams of each class for one target (``sitl`` or ``agent``)."""

    def __init__(self, target: str, rng: np.random.Generator, target_sysid: int = 1) -> None:
        if target not in TARGETS:
            raise ValueError(f"fuzz target must be one of {', '.join(TARGETS)}, got {target!r}")
        self.target, self.rng, self.sysid = target, rng, target_sysid
        src = (GCS_SYSID, GCS_COMPID) if target == "sitl" else (target_sysid, 1)
        self._mav = mavlink.MAVLink(None, srcSystem=src[0], srcComponent=src[1])
        self._types = _SITL_TYPES if target == "sitl" else _AGENT_TYPES
        self._layouts = {cls: _layout(cls) for cls in self._types}
        self._unknown_ids = np.array([i for i in range(256) if i not in mavlink.mavlink_map], dtype=np.int64)
        self._makers: dict[str, Callable[[], bytes]] = {
            "random_bytes": self.random_bytes, "truncated": self.truncated, "wrong_length": self.wrong_length,
            "bad_crc": self.bad_crc, "unknown_msgid": self.unknown_msgid,
            "valid_crc_mutation": self.valid_crc_mutation, "mixed": self.mixed,
        }

    def make(self, kind: str) -> bytes:
        return self._makers[kind]()

    # ------------------------------------------------------------------ building blocks
    def _bytes(self, n: int) -> bytes:
        return self.rng.integers(0, 256, size=n, dtype=np.uint8).tobytes()

    def _frame(self, cls: type[mavlink.MAVLink_message], payload: bytes) -> bytes:
        """``payload`` (wire order) framed by pymavlink with ``cls``'s CRC_EXTRA."""
        frame = mavlink.MAVLink_message(cls.id, cls.msgname)._pack(self._mav, cls.crc_extra, payload)
        self._mav.seq = (self._mav.seq + 1) & 0xFF
        return frame

    def _template_payload(self, cls: type[mavlink.MAVLink_message]) -> bytearray:
        """A plausible payload: random fields, with the target's ids where the message has them."""
        payload = bytearray(self._bytes(cls.unpacker.size))
        values = list(cls.unpacker.unpack(bytes(payload)))
        names = cls.ordered_fieldnames
        for i, name in enumerate(names):
            if name == "target_system":
                values[i] = self.sysid if self.rng.random() < 0.9 else int(self.rng.integers(0, 256))
            elif name == "target_component":
                values[i] = 1 if self.rng.random() < 0.9 else 0
            elif name == "command":
                values[i] = int(self.rng.choice(_COMMANDS))
            elif isinstance(values[i], float):
                values[i] = float(self.rng.normal(0.0, 100.0))
        return bytearray(cls.unpacker.pack(*values))

    def _valid(self) -> bytes:
        cls = self._types[int(self.rng.integers(len(self._types)))]
        return self._frame(cls, bytes(self._template_payload(cls)))

    # ------------------------------------------------------------------ classes
    def random_bytes(self) -> bytes:
        data = bytearray(self._bytes(int(self.rng.integers(1, 401))))
        if self.rng.random() < 1 / 3:
            data[0] = 0xFD if self.rng.random() < 0.75 else 0xFE
        return bytes(data)

    def truncated(self) -> bytes:
        frame = self._valid()
        return frame[:int(self.rng.integers(1, len(frame)))]

    def wrong_length(self) -> bytes:
        choice = self.rng.random()
        if choice < 0.05:
            return b""
        cls = self._types[int(self.rng.integers(len(self._types)))]
        payload = bytes(self._template_payload(cls))
        if choice < 0.55:  # the length byte lies, the rest is intact
            frame = bytearray(self._frame(cls, payload))
            lies = [v for v in range(256) if v != frame[1]]
            frame[1] = 0 if self.rng.random() < 0.3 else int(self.rng.choice(lies))
            return bytes(frame)
        # a valid CRC over a payload of the wrong size: empty, or longer than the message
        size = 0 if self.rng.random() < 0.4 else min(255, cls.unpacker.size + int(self.rng.integers(1, 200)))
        body = (payload + self._bytes(size))[:size]
        header = struct.pack("<BBBBBBBHB", 0xFD, size, 0, 0, self._mav.seq, self._mav.srcSystem,
                             self._mav.srcComponent, cls.id & 0xFFFF, cls.id >> 16)
        return header + body + struct.pack("<H", _crc(header[1:] + body + bytes((cls.crc_extra,))))

    def bad_crc(self) -> bytes:
        frame = bytearray(self._valid())
        flip = int(self.rng.integers(1, 1 << 16))
        frame[-2] ^= flip & 0xFF
        frame[-1] ^= flip >> 8
        return bytes(frame)

    def unknown_msgid(self) -> bytes:
        body = self._bytes(int(self.rng.integers(0, 256)))
        if self.rng.random() < 0.2:  # MAVLink 1, an 8-bit id the dialect lacks
            msgid = int(self.rng.choice(self._unknown_ids))
            header = struct.pack("<BBBBBB", 0xFE, len(body), 0, GCS_SYSID, GCS_COMPID, msgid)
        else:
            while (msgid := int(self.rng.integers(0, 1 << 24))) in mavlink.mavlink_map:
                pass
            header = struct.pack("<BBBBBBBHB", 0xFD, len(body), 0, 0, 0, GCS_SYSID, GCS_COMPID,
                                 msgid & 0xFFFF, msgid >> 16)
        extra = int(self.rng.integers(0, 256))
        return header + body + struct.pack("<H", _crc(header[1:] + body + bytes((extra,))))

    def valid_crc_mutation(self) -> bytes:
        cls = self._types[int(self.rng.integers(len(self._types)))]
        payload = self._template_payload(cls)
        for _ in range(int(self.rng.integers(1, 5))):
            self._mutate(payload, self._layouts[cls])
        return self._frame(cls, bytes(payload))

    def _mutate(self, payload: bytearray, layout: list[tuple[int, str, int]]) -> None:
        offset, code, count = layout[int(self.rng.integers(len(layout)))]
        how = self.rng.random()
        if code in "fd" and how < 0.6:
            value = float(self.rng.choice(_SPECIAL_FLOATS))
            struct.pack_into("<" + code, payload, offset + struct.calcsize(code) * int(self.rng.integers(count)), value)
        elif code in "bBhHiIqQ" and how < 0.6:
            size = struct.calcsize(code)
            extremes = (0, 1, 255, (1 << (8 * size)) - 1, 1 << (8 * size - 1))
            extreme = extremes[int(self.rng.integers(len(extremes)))] & ((1 << (8 * size)) - 1)
            payload[offset:offset + size] = extreme.to_bytes(size, "little")
        elif code == "s":
            n = count if count else 1
            payload[offset:offset + n] = self._bytes(n)
        else:
            i = int(self.rng.integers(len(payload)))
            payload[i] ^= 1 << int(self.rng.integers(8))

    def mixed(self) -> bytes:
        parts: list[bytes] = []
        for _ in range(int(self.rng.integers(2, 6))):
            kind = str(self.rng.choice(CLASSES[:-1])) if self.rng.random() < 0.7 else "valid"
            parts.append(self._valid() if kind == "valid" else self.make(kind))
        return b"".join(parts)


def _crc(data: bytes) -> int:
    from pymavlink.generator.mavcrc import x25crc

    return x25crc(data).crc


def campaign(target: str, n_datagrams: int, seed: int, target_sysid: int = 1) -> list[tuple[str, bytes]]:
    """``n_datagrams`` (class, datagram) pairs, the classes in equal shares, shuffled; a
    function of ``seed`` alone."""
    if n_datagrams < 0:
        raise ValueError(f"n_datagrams must be >= 0, got {n_datagrams}")
    rng = np.random.default_rng(seed)
    factory = DatagramFactory(target, rng, target_sysid)
    kinds = np.array([CLASSES[i % len(CLASSES)] for i in range(n_datagrams)], dtype=object)
    rng.shuffle(kinds)
    return [(str(kind), factory.make(str(kind))) for kind in kinds]


def describe(items: list[tuple[str, bytes]]) -> dict[str, Any]:
    """Datagrams and bytes per class."""
    out: dict[str, Any] = {kind: {"datagrams": 0, "bytes": 0} for kind in CLASSES}
    for kind, data in items:
        out[kind]["datagrams"] += 1
        out[kind]["bytes"] += len(data)
    return out
