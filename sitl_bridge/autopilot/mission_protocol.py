"""The MAVLink mission protocol of one vehicle: upload, download and clear of the mission,
fence and rally lists, answered as PX4's ``MavlinkMissionManager``
(``src/modules/mavlink/mavlink_mission.cpp``) answers them.

- Upload: MISSION_COUNT -> MISSION_REQUEST_INT(0) ... each MISSION_ITEM(_INT) -> the next
  request; the last item -> MISSION_ACK ACCEPTED and the list replaces the stored one
  (``handle_mission_count``, ``handle_mission_item_both``). A count over the list's limit:
  MAV_MISSION_NO_SPACE; a count of 0 clears the list (ACCEPTED). An item whose seq is not the
  one requested is ignored (PX4 asks again after the retry timeout); a bad item ends the
  transfer with its MAV_MISSION_RESULT (:func:`.mission_items.check_item`). A MISSION_COUNT
  during an upload from the same partner before any item re-requests item 0, otherwise it is
  refused (MAV_MISSION_ERROR, "WPM: REJ. CMD: Busy").
- Download: MISSION_REQUEST_LIST -> MISSION_COUNT; MISSION_REQUEST(_INT) of the expected
  seq (or the previous one again) -> the item; any other seq -> MAV_MISSION_ERROR ("WPM: REJ.
  CMD: Req. WP was unexpected") and the transfer ends; the client's MISSION_ACK ends it too
  (``handle_mission_request_both``, ``handle_mission_ack``). A request with no transfer is
  ignored, as PX4 does. MISSION_REQUEST answers with MISSION_ITEM (float), _INT with _INT.
- MISSION_CLEAR_ALL clears one list or all (MAV_MISSION_TYPE_ALL) when idle
  (``handle_mission_clear_all``).
- Timeouts (``MavlinkMissionManager::send``): during an upload the last request is sent again
  after :data:`RETRY_TIMEOUT_S` without an answer; any transfer without a message from the
  partner for :data:`PROTOCOL_TIMEOUT_S` ends with "Operation timeout" (``mavlink_mission.h``:
  MAVLINK_MISSION_RETRY_TIMEOUT_DEFAULT, MAVLINK_MISSION_PROTOCOL_TIMEOUT_DEFAULT).
- Not in PX4: a list type other than mission, fence and rally is answered with
  MAV_MISSION_UNSUPPORTED; the limits of :data:`MAX_ITEMS` are ours (PX4 sizes them from its
  dataman storage, ``MAX_COUNT``).

Every refusal is counted in ``counters`` by reason (``mission_*``), the server's statistics.
Times are simulated seconds.
"""

from __future__ import annotations

import logging
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink

from sitl_bridge.autopilot.mission_items import FENCE, MISSION, RALLY, MissionItem, check_item, item_from_message

log = logging.getLogger(__name__)

LIST_TYPES = (MISSION, FENCE, RALLY)
#: Most items each list holds (ours; see module docstring).
MAX_ITEMS = {MISSION: 500, FENCE: 64, RALLY: 16}
RETRY_TIMEOUT_S = 0.5
PROTOCOL_TIMEOUT_S = 5.0

IDLE, SENDLIST, GETLIST = "idle", "sendlist", "getlist"


@dataclass
class MissionLists:
    """The stored lists by MAV_MISSION_TYPE and the mission's current item."""

    items: dict[int, tuple[MissionItem, ...]] = field(default_factory=lambda: dict.fromkeys(LIST_TYPES, ()))
    current_seq: int = 0


class MissionProtocol:
    """One vehicle's mission manager. ``send`` queues a reply, ``text(severity, text)`` a
    STATUSTEXT, ``on_stored(mission_type)`` is told when a list changed."""

    def __init__(self, lists: MissionLists, send: Callable[[mavlink.MAVLink_message], None],
                 text: Callable[[int, str], None], counters: Counter[str],
                 on_stored: Callable[[int], None] = lambda mission_type: None) -> None:
        self.lists, self._send, self._text, self.counters, self._on_stored = lists, send, text, counters, on_stored
        self.state = IDLE
        self.mission_type = MISSION
        self.partner: tuple[int, int] = (0, 0)
        self.transfer_seq = 0
        self.transfer_count = 0
        self._received: list[MissionItem] = []
        self._int_mode = True
        self._last_recv_s = 0.0
        self._last_sent_s = 0.0

    # ------------------------------------------------------------------ helpers

    def _ack(self, target: tuple[int, int], result: int, mission_type: int | None = None) -> None:
        if result != mavlink.MAV_MISSION_ACCEPTED:
            self.counters[f"mission_{_result_name(result)}"] += 1
        kind = self.mission_type if mission_type is None else mission_type
        self._send(mavlink.MAVLink_mission_ack_message(target[0], target[1], result, kind))

    def _critical(self, text: str, counter: str) -> None:
        self.counters[counter] += 1
        self._text(mavlink.MAV_SEVERITY_CRITICAL, text)

    def _request(self, now_s: float) -> None:
        self._last_sent_s = now_s
        cls = mavlink.MAVLink_mission_request_int_message if self._int_mode else mavlink.MAVLink_mission_request_message
        self._send(cls(self.partner[0], self.partner[1], self.transfer_seq, self.mission_type))

    def _idle(self) -> None:
        self.state = IDLE

    # ------------------------------------------------------------------ messages

    def handle(self, msg: mavlink.MAVLink_message, now_s: float) -> None:
        """One mission-protocol message addressed to this vehicle."""
        kind = msg.get_type()
        sender = (msg.get_srcSystem(), msg.get_srcComponent())
        if kind == "MISSION_COUNT":
            self._count(msg, sender, now_s)
        elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            self._int_mode = kind == "MISSION_ITEM_INT"
            self._item(msg, sender, now_s)
        elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            self._int_mode = kind == "MISSION_REQUEST_INT"
            self._request_item(msg, sender, now_s)
        elif kind == "MISSION_REQUEST_LIST":
            self._request_list(msg, sender, now_s)
        elif kind == "MISSION_CLEAR_ALL":
            self._clear_all(msg, sender)
        elif kind == "MISSION_ACK":
            self._client_ack(msg, sender, now_s)

    def _count(self, msg: mavlink.MAVLink_message, sender: tuple[int, int], now_s: float) -> None:
        if msg.mission_type not in LIST_TYPES:
            self._ack(sender, mavlink.MAV_MISSION_UNSUPPORTED, msg.mission_type)
            return
        if self.state == GETLIST:
            self._last_recv_s = now_s
            if sender != self.partner:
                self._ack(sender, mavlink.MAV_MISSION_ERROR, msg.mission_type)
            elif self.transfer_seq == 0:
                self._request(now_s)  # our first request was lost
            else:
                self._critical("WPM: REJ. CMD: Busy", "mission_busy")
                self._ack(self.partner, mavlink.MAV_MISSION_ERROR)
            return
        if self.state == SENDLIST:
            self._critical("WPM: IGN MISSION_COUNT: Busy", "mission_busy")
            self._ack(sender, mavlink.MAV_MISSION_ERROR, msg.mission_type)
            return
        self._last_recv_s = now_s
        self.partner, self.mission_type = sender, msg.mission_type
        if msg.count > MAX_ITEMS[msg.mission_type]:
            self._ack(sender, mavlink.MAV_MISSION_NO_SPACE)
            return
        if msg.count == 0:
            self._store(())
            self._ack(sender, mavlink.MAV_MISSION_ACCEPTED)
            return
        self.state, self.transfer_seq, self.transfer_count, self._received = GETLIST, 0, msg.count, []
        self._int_mode = True
        self._request(now_s)

    def _item(self, msg: mavlink.MAVLink_message, sender: tuple[int, int], now_s: float) -> None:
        if sender != self.partner:
            self._critical("REJ. MIS ITEM: partner id mismatch", "mission_partner_mismatch")
            return
        if msg.mission_type != self.mission_type:
            self._ack(self.partner, mavlink.MAV_MISSION_ERROR)
            return
        if self.state == IDLE:
            if self.transfer_seq == msg.seq + 1:  # our last ACK was lost
                self._send(mavlink.MAVLink_mission_ack_message(sender[0], sender[1], mavlink.MAV_MISSION_ACCEPTED,
                                                               self.mission_type))
            else:
                self._critical("IGN MISSION_ITEM: No transfer", "mission_no_transfer")
                self._ack(self.partner, mavlink.MAV_MISSION_ERROR)
            return
        if self.state == SENDLIST:
            self._critical("IGN MISSION_ITEM: Busy", "mission_busy")
            self._ack(self.partner, mavlink.MAV_MISSION_ERROR)
            return
        self._last_recv_s = now_s
        if msg.seq != self.transfer_seq:
            self.counters["mission_unexpected_seq"] += 1  # PX4 ignores it and asks again
            return
        try:
            item = item_from_message(msg)
        except ValueError:
            item = None
        result = mavlink.MAV_MISSION_INVALID_PARAM5_X if item is None else check_item(item)
        if result != mavlink.MAV_MISSION_ACCEPTED:
            if result != mavlink.MAV_MISSION_ERROR:
                self._text(mavlink.MAV_SEVERITY_CRITICAL, "IGN MISSION_ITEM: Invalid item")
            self._ack(self.partner, result)
            self._idle()
            return
        self._received.append(item)  # type: ignore[arg-type]
        self.transfer_seq = msg.seq + 1
        if self.transfer_seq < self.transfer_count:
            self._request(now_s)
            return
        self._idle()
        self._store(tuple(self._received))
        self._ack(self.partner, mavlink.MAV_MISSION_ACCEPTED)

    def _store(self, items: tuple[MissionItem, ...]) -> None:
        self.lists.items[self.mission_type] = items
        if self.mission_type == MISSION:
            marked = [i.seq for i in items if i.current]
            self.lists.current_seq = marked[0] if marked else 0
        self._on_stored(self.mission_type)

    def _request_item(self, msg: mavlink.MAVLink_message, sender: tuple[int, int], now_s: float) -> None:
        if self.state == IDLE:
            self.counters["mission_no_transfer"] += 1  # PX4 ignores it silently (buggy OSDs)
            return
        if sender != self.partner:
            self._critical("WPM: REJ. CMD: partner id mismatch", "mission_partner_mismatch")
            return
        if self.state == GETLIST:
            self._critical("WPM: REJ. CMD: Busy", "mission_busy")
            return
        if msg.mission_type != self.mission_type:
            self.counters["mission_wrong_type"] += 1
            return
        self._last_recv_s = now_s
        if msg.seq == self.transfer_seq and self.transfer_seq < self.transfer_count:
            self.transfer_seq += 1
        elif msg.seq != self.transfer_seq - 1:
            self._idle()
            self._ack(self.partner, mavlink.MAV_MISSION_ERROR)
            self._text(mavlink.MAV_SEVERITY_CRITICAL, "WPM: REJ. CMD: Req. WP was unexpected")
            return
        items = self.lists.items[self.mission_type]
        if msg.seq >= len(items):
            self._idle()
            self._ack(self.partner, mavlink.MAV_MISSION_ERROR)
            return
        current = self.lists.current_seq if self.mission_type == MISSION else -1
        item = items[msg.seq]
        self._send(item.to_int_message(self.partner, current) if self._int_mode
                   else item.to_float_message(self.partner, current))

    def _request_list(self, msg: mavlink.MAVLink_message, sender: tuple[int, int], now_s: float) -> None:
        if msg.mission_type not in LIST_TYPES:
            self._ack(sender, mavlink.MAV_MISSION_UNSUPPORTED, msg.mission_type)
            return
        if self.state == SENDLIST and self.transfer_seq == self.transfer_count:
            self._idle()  # everything was sent, the ACK never came
        same = self.state == SENDLIST and msg.mission_type == self.mission_type and sender == self.partner
        if self.state != IDLE and not same:
            self.counters["mission_busy"] += 1
            self._text(mavlink.MAV_SEVERITY_INFO, "Mission download request ignored, already active")
            return
        self._last_recv_s = now_s
        self.state, self.mission_type, self.partner = SENDLIST, msg.mission_type, sender
        self.transfer_seq, self.transfer_count = 0, len(self.lists.items[msg.mission_type])
        self._last_sent_s = now_s
        self._send(mavlink.MAVLink_mission_count_message(sender[0], sender[1], self.transfer_count, self.mission_type))

    def _clear_all(self, msg: mavlink.MAVLink_message, sender: tuple[int, int]) -> None:
        if self.state != IDLE:
            self._critical("WPM: IGN CLEAR CMD: Busy", "mission_busy")
            return
        kinds = LIST_TYPES if msg.mission_type == mavlink.MAV_MISSION_TYPE_ALL else (msg.mission_type,)
        if any(k not in LIST_TYPES for k in kinds):
            self._ack(sender, mavlink.MAV_MISSION_UNSUPPORTED, msg.mission_type)
            return
        for kind in kinds:
            self.mission_type = kind
            self._store(())
        self._send(mavlink.MAVLink_mission_ack_message(sender[0], sender[1], mavlink.MAV_MISSION_ACCEPTED,
                                                       msg.mission_type))

    def _client_ack(self, msg: mavlink.MAVLink_message, sender: tuple[int, int], now_s: float) -> None:
        if sender != self.partner:
            if self.state != IDLE:
                self._critical("REJ. WP CMD: partner id mismatch", "mission_partner_mismatch")
            return
        if self.state == SENDLIST and msg.mission_type == self.mission_type:
            self._last_recv_s = now_s
            self._idle()
        elif self.state == GETLIST and msg.type == mavlink.MAV_MISSION_OPERATION_CANCELLED:
            self._idle()

    # ------------------------------------------------------------------ time

    def tick(self, now_s: float) -> None:
        """Retries and timeouts (module docstring); call every tick."""
        if self.state == IDLE:
            return
        if now_s - self._last_recv_s > PROTOCOL_TIMEOUT_S:
            self._critical("Operation timeout", "mission_timeout")
            self._idle()
        elif self.state == GETLIST and now_s - self._last_sent_s > RETRY_TIMEOUT_S:
            self._request(now_s)


def _result_name(result: int) -> str:
    entry = mavlink.enums["MAV_MISSION_RESULT"].get(result)
    name = entry.name if entry is not None else str(result)
    return name.removeprefix("MAV_MISSION_").lower()
