"""What a vehicle's ``.tlog`` says: its status texts, and the commands and setpoints it got.

The server writes every frame it sends and receives to ``vehicle<sysid>.tlog`` (8-byte
timestamp, then the frame; pymavlink's tools read it). Frames whose source system is the
vehicle's own are what it said; every other source is a client talking to it.
Timestamps are seconds on the swarm clock (simulated Unix time).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

#: STATUSTEXTs that report a failsafe or a fence breach (PX4's wording, as the simulator says it).
FAILSAFE_RE = re.compile(r"^(Failsafe|Geofence)", re.IGNORECASE)
CRASH_RE = re.compile(r"^Crash", re.IGNORECASE)

#: Commands that move a vehicle: arming, take-off, mode changes, landing, return.
MOVING_COMMANDS = frozenset({
    mavlink.MAV_CMD_COMPONENT_ARM_DISARM, mavlink.MAV_CMD_NAV_TAKEOFF, mavlink.MAV_CMD_DO_SET_MODE,
    mavlink.MAV_CMD_NAV_LAND, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, mavlink.MAV_CMD_DO_REPOSITION,
})
SETPOINT_MESSAGES = frozenset({"SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT",
                               "SET_ATTITUDE_TARGET"})


@dataclass(frozen=True)
class StatusText:
    t_s: float
    severity: int
    text: str


@dataclass
class TlogSummary:
    """One vehicle's log: texts it sent, commands (id -> count) and setpoints (name -> count)
    it received from clients, with the time of the first moving command."""

    sysid: int
    texts: list[StatusText] = field(default_factory=list)
    commands_received: dict[int, int] = field(default_factory=dict)
    setpoints_received: dict[str, int] = field(default_factory=dict)
    set_mode_received: int = 0
    frames: int = 0
    frames_received: int = 0

    def failsafes(self) -> list[StatusText]:
        return [t for t in self.texts if FAILSAFE_RE.match(t.text)]

    def crashes(self) -> list[StatusText]:
        return [t for t in self.texts if CRASH_RE.match(t.text)]

    def moving_commands(self) -> int:
        """How many arming / take-off / mode / land / RTL commands and SET_MODEs it received."""
        return sum(n for cmd, n in self.commands_received.items() if cmd in MOVING_COMMANDS) + self.set_mode_received


#: Message ids worth decoding (the rest of a tlog, telemetry at 50 Hz, is only counted).
_INTERESTING = {
    mavlink.MAVLINK_MSG_ID_STATUSTEXT: "STATUSTEXT", mavlink.MAVLINK_MSG_ID_COMMAND_LONG: "COMMAND_LONG",
    mavlink.MAVLINK_MSG_ID_COMMAND_INT: "COMMAND_INT", mavlink.MAVLINK_MSG_ID_SET_MODE: "SET_MODE",
    mavlink.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED: "SET_POSITION_TARGET_LOCAL_NED",
    mavlink.MAVLINK_MSG_ID_SET_POSITION_TARGET_GLOBAL_INT: "SET_POSITION_TARGET_GLOBAL_INT",
    mavlink.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET: "SET_ATTITUDE_TARGET",
}


def iter_frames(data: bytes):
    """(time_s, sysid, msgid, frame bytes) of each record of a tlog's bytes; stops at a torn
    or unknown record. Frames are MAVLink 2 (0xFD, signed or not) or MAVLink 1 (0xFE)."""
    i, n = 0, len(data)
    while i + 8 + 8 <= n:
        stamp_us = int.from_bytes(data[i:i + 8], "big")
        start = i + 8
        magic = data[start]
        if magic == 0xFD:
            length = 12 + data[start + 1] + (13 if data[start + 2] & 0x01 else 0)
            sysid, msgid = data[start + 5], int.from_bytes(data[start + 7:start + 10], "little")
        elif magic == 0xFE:
            length = 8 + data[start + 1]
            sysid, msgid = data[start + 3], data[start + 5]
        else:
            return
        if start + length > n:
            return
        yield stamp_us / 1e6, sysid, msgid, data[start:start + length]
        i = start + length


def read_tlog(path: str | Path, sysid: int) -> TlogSummary:
    """Read ``path`` (the log of vehicle ``sysid``); a torn last record is ignored, a frame
    that fails its checksum is skipped."""
    summary = TlogSummary(sysid=sysid)
    decoder = mavlink.MAVLink(None)
    decoder.robust_parsing = True
    for t_s, src, msgid, frame in iter_frames(Path(path).read_bytes()):
        summary.frames += 1
        summary.frames_received += src != sysid
        kind = _INTERESTING.get(msgid)
        if kind is None:
            continue
        try:
            msg = decoder.decode(bytearray(frame))
        except mavlink.MAVError:
            continue
        own = src == sysid
        if own and kind == "STATUSTEXT":
            summary.texts.append(StatusText(t_s, int(msg.severity), str(msg.text).rstrip("\x00")))
        elif not own and kind in ("COMMAND_LONG", "COMMAND_INT"):
            summary.commands_received[int(msg.command)] = summary.commands_received.get(int(msg.command), 0) + 1
        elif not own and kind in SETPOINT_MESSAGES:
            summary.setpoints_received[kind] = summary.setpoints_received.get(kind, 0) + 1
        elif not own and kind == "SET_MODE":
            summary.set_mode_received += 1
    return summary
