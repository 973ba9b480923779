"""COMMAND_LONG with COMMAND_ACK and PARAM_SET with PARAM_VALUE, retried, for the pymavlink link.

As MAVSDK does: each try waits ``ack_timeout_s`` (0.5 s) for the COMMAND_ACK of the same
command from the vehicle, up to 3 tries (``confirmation`` counts the re-sends);
MAV_RESULT_IN_PROGRESS extends the wait. ACCEPTED returns; DENIED, TEMPORARILY_REJECTED,
UNSUPPORTED, FAILED and the rest raise :class:`~sitl_bridge.links.base.CommandRejectedError`
naming the result.
"""

from __future__ import annotations

import math
import threading
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from sitl_bridge.links.base import Clock, CommandRejectedError, LinkError
from sitl_bridge.links.pymavlink_io import MavlinkIO

#: MAV_RESULT names, without the prefix, as pymavlink's common dialect ships them, plus the two
#: results MAVLink defines that pymavlink 2.4's ``MAV_RESULT`` enum lacks (its 9 is ENUM_END).
MAV_RESULT_NAMES = {value: entry.name.removeprefix("MAV_RESULT_")
                    for value, entry in mavlink.enums["MAV_RESULT"].items() if not entry.name.endswith("ENUM_END")}
MAV_RESULT_NAMES.setdefault(6, "CANCELLED")
MAV_RESULT_NAMES.setdefault(9, "COMMAND_UNSUPPORTED_MAV_FRAME")
IN_PROGRESS_WAIT_S = 5.0


class CommandChannel:
    """Commands and parameter writes to one vehicle (``sysid``, component 1)."""

    def __init__(self, io: MavlinkIO, sysid: int, clock: Clock, *, ack_timeout_s: float = 0.5,
                 tries: int = 3) -> None:
        self._io = io
        self._sysid = sysid
        self._clock = clock
        self._ack_timeout_s = ack_timeout_s
        self._tries = tries
        self._cond = threading.Condition()
        self._acks: dict[int, int] = {}  # command -> latest MAV_RESULT
        self._params: dict[str, float] = {}  # name -> latest PARAM_VALUE value

    # called by the link's reader thread
    def on_ack(self, msg: Any) -> None:
        if msg.target_system not in (0, self._io.conn.mav.srcSystem):
            return
        with self._cond:
            self._acks[msg.command] = msg.result
            self._cond.notify_all()

    def on_param_value(self, msg: Any) -> None:
        name = msg.param_id if isinstance(msg.param_id, str) else bytes(msg.param_id).decode("ascii", "replace")
        with self._cond:
            self._params[name.rstrip("\x00")] = msg.param_value
            self._cond.notify_all()

    def send_long(self, command: int, *params: float, confirmation: int = 0) -> None:
        """Send COMMAND_LONG without waiting (params padded with 0 to seven)."""
        values = [float(p) for p in params] + [0.0] * (7 - len(params))
        self._io.send(lambda m: m.command_long_encode(self._sysid, 1, command, confirmation, *values))

    def command(self, what: str, command: int, *params: float) -> None:
        """Send ``command`` and wait for ACCEPTED; CommandRejectedError or LinkError otherwise."""
        for attempt in range(self._tries):
            with self._cond:
                self._acks.pop(command, None)
            self.send_long(command, *params, confirmation=attempt)
            result = self._wait_ack(command)
            if result is None:
                continue
            if result == mavlink.MAV_RESULT_ACCEPTED:
                return
            name = MAV_RESULT_NAMES.get(result, str(result))
            raise CommandRejectedError(f"pymavlink link: {what} (MAV_CMD {command}) refused by the vehicle: {name}")
        raise LinkError(f"pymavlink link: {what} (MAV_CMD {command}): no COMMAND_ACK after {self._tries} tries "
                        f"of {self._ack_timeout_s:g} s")

    def _wait_ack(self, command: int) -> int | None:
        deadline = self._clock() + self._ack_timeout_s
        with self._cond:
            while True:
                result = self._acks.get(command)
                if result == mavlink.MAV_RESULT_IN_PROGRESS:
                    self._acks.pop(command, None)
                    deadline = self._clock() + IN_PROGRESS_WAIT_S
                elif result is not None:
                    return result
                remaining = deadline - self._clock()
                if remaining <= 0:
                    return None
                self._cond.wait(remaining)

    def set_param_float(self, name: str, value: float) -> None:
        """PARAM_SET a REAL32 parameter and wait for the vehicle to echo it in PARAM_VALUE."""
        encoded = name.encode("ascii")
        for _ in range(self._tries):
            with self._cond:
                self._params.pop(name, None)
            self._io.send(lambda m: m.param_set_encode(self._sysid, 1, encoded, value, mavlink.MAV_PARAM_TYPE_REAL32))
            deadline = self._clock() + self._ack_timeout_s
            with self._cond:
                while name not in self._params and self._clock() < deadline:
                    self._cond.wait(max(0.0, deadline - self._clock()))
                echoed = self._params.get(name)
            if echoed is None:
                continue
            if not math.isclose(echoed, value, rel_tol=1e-6, abs_tol=1e-6):
                raise CommandRejectedError(f"pymavlink link: parameter {name} set to {value:g} but the vehicle "
                                      f"holds {echoed:g}")
            return
        raise LinkError(f"pymavlink link: parameter {name}: no PARAM_VALUE after {self._tries} tries")
