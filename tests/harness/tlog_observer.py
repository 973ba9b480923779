"""Server-side truth for fault tests, read while the swarm flies: a vehicle's tlog, tailed.

The simulated autopilot writes every frame it sends and receives to ``vehicle<sysid>.tlog``
unbuffered (:mod:`sitl_bridge.mavlink.tlog`), so reading the file's new bytes tells what
the vehicle said (HEARTBEAT modes, STATUSTEXTs) and what clients sent it (commands,
setpoints), stamped in simulated seconds (the swarm clock), as they happen.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

from sitl_bridge.swarm.tlogs import iter_frames

#: PX4 custom modes (main mode << 16 | sub mode << 24) as the simulator reports them.
PX4_MODES = {(4 << 16) | (3 << 24): "HOLD", 6 << 16: "OFFBOARD", (4 << 16) | (2 << 24): "TAKEOFF",
             (4 << 16) | (6 << 24): "LAND", (4 << 16) | (5 << 24): "RTL"}
_WATCHED = {mavlink.MAVLINK_MSG_ID_HEARTBEAT, mavlink.MAVLINK_MSG_ID_STATUSTEXT, mavlink.MAVLINK_MSG_ID_COMMAND_LONG,
            mavlink.MAVLINK_MSG_ID_COMMAND_INT, mavlink.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED}


@dataclass(frozen=True)
class TlogEvent:
    """One frame of interest: ``t_s`` its tlog stamp (swarm seconds), ``seen_s`` the wall
    (monotonic) time this reader found it, ``own`` whether the vehicle sent it; ``kind`` is
    ``mode`` (value: PX4 mode name and armed flag), ``text``, ``command`` (value: the
    MAV_CMD number) or ``setpoint``."""

    t_s: float
    seen_s: float
    own: bool
    kind: str
    value: object = None


class TlogTail:
    """Reads ``path`` (vehicle ``sysid``'s tlog) incrementally; :meth:`poll` returns new events."""

    def __init__(self, path: str | Path, sysid: int) -> None:
        self.path = Path(path)
        self.sysid = sysid
        self.events: list[TlogEvent] = []
        self.frames = 0
        self._offset = 0
        self._decoder = mavlink.MAVLink(None)
        self._decoder.robust_parsing = True
        self._last_mode: tuple[str, bool] | None = None

    def poll(self) -> list[TlogEvent]:
        if not self.path.exists():
            return []
        with open(self.path, "rb") as handle:
            handle.seek(self._offset)
            data = handle.read()
        seen, new = time.monotonic(), []
        for t_s, src, msgid, frame in iter_frames(data):
            self._offset += 8 + len(frame)
            self.frames += 1
            if msgid not in _WATCHED:
                continue
            event = self._event(t_s, seen, src == self.sysid, msgid, frame)
            if event is not None:
                new.append(event)
        self.events.extend(new)
        return new

    def _event(self, t_s: float, seen: float, own: bool, msgid: int, frame: bytes) -> TlogEvent | None:
        if msgid == mavlink.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED:
            return None if own else TlogEvent(t_s, seen, own, "setpoint")
        try:
            msg = self._decoder.decode(bytearray(frame))
        except mavlink.MAVError:
            return None
        if msgid == mavlink.MAVLINK_MSG_ID_HEARTBEAT and own:
            mode = (PX4_MODES.get(int(msg.custom_mode), str(msg.custom_mode)),
                    bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED))
            if mode == self._last_mode:
                return None
            self._last_mode = mode
            return TlogEvent(t_s, seen, own, "mode", mode)
        if msgid == mavlink.MAVLINK_MSG_ID_STATUSTEXT and own:
            return TlogEvent(t_s, seen, own, "text", str(msg.text).rstrip("\x00"))
        if msgid in (mavlink.MAVLINK_MSG_ID_COMMAND_LONG, mavlink.MAVLINK_MSG_ID_COMMAND_INT) and not own:
            return TlogEvent(t_s, seen, own, "command", int(msg.command))
        return None

    def last_client_frame_s(self) -> float | None:
        """Stamp of the latest setpoint or command a client sent (swarm seconds)."""
        return next((e.t_s for e in reversed(self.events) if not e.own), None)
