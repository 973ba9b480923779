"""MAV_CMD handling: every COMMAND_LONG / COMMAND_INT gets exactly one COMMAND_ACK.

Implemented (PX4 semantics): COMPONENT_ARM_DISARM (400, p2 = 21196 forces), NAV_TAKEOFF (22,
p7 altitude AMSL or NaN), NAV_LAND (21), NAV_RETURN_TO_LAUNCH (20), NAV_LOITER_UNLIM (17,
Hold), DO_SET_MODE (176, :mod:`~sitl_bridge.autopilot.set_mode`), DO_REPOSITION (192), SET_MESSAGE_INTERVAL (511),
GET_MESSAGE_INTERVAL (510), REQUEST_MESSAGE (512), REQUEST_AUTOPILOT_CAPABILITIES (520),
PREFLIGHT_REBOOT_SHUTDOWN (246, reboot only), MISSION_START (300), DO_SET_MISSION_CURRENT
(224). Anything else: MAV_RESULT_UNSUPPORTED.
Parameters that must be numbers but are NaN or infinite: MAV_RESULT_DENIED, counted as
``invalid_value``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import common as mavlink

from sitl_bridge.autopilot.mission_flight import current_message
from sitl_bridge.autopilot.modes import FlightMode
from sitl_bridge.autopilot.set_mode import px4_set_mode

if TYPE_CHECKING:
    from sitl_bridge.autopilot.handler import VehicleHandler

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
DENIED = mavlink.MAV_RESULT_DENIED
UNSUPPORTED = mavlink.MAV_RESULT_UNSUPPORTED
FORCE_MAGIC = 21196


@dataclass(frozen=True)
class Command:
    """A command from COMMAND_LONG or COMMAND_INT. For COMMAND_INT, x and y arrive as
    integers (degE7 in global frames) and are kept as given in p5/p6; ``is_int`` says so."""

    command: int
    params: tuple[float, float, float, float, float, float, float]
    is_int: bool = False
    frame: int = 0


def _finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


def _arm_disarm(h: VehicleHandler, c: Command, now_s: float) -> int:
    p1, p2 = c.params[0], c.params[1]
    if not _finite(p1) or p1 not in (0.0, 1.0):
        h.rejects["invalid_value"] += 1
        return DENIED
    force = p2 == FORCE_MAGIC
    return h.ap.arm(now_s, force) if p1 == 1.0 else h.ap.disarm(now_s, force, reason="commanded")


def _takeoff(h: VehicleHandler, c: Command, now_s: float) -> int:
    alt = c.params[6]
    if math.isinf(alt):
        h.rejects["invalid_value"] += 1
        return DENIED
    return h.ap.takeoff(alt, now_s, home_alt_amsl_m=h.origin.alt_m)


def _set_mode(h: VehicleHandler, c: Command, now_s: float) -> int:
    """DO_SET_MODE as PX4's Commander answers it (:func:`~sitl_bridge.autopilot.set_mode.px4_set_mode`:
    param1's MAV_MODE_FLAG_CUSTOM_MODE_ENABLED decides whether params 2-3 or the base mode choose)."""
    return px4_set_mode(h, c.params[0], c.params[1], c.params[2], now_s)


def _reposition(h: VehicleHandler, c: Command, now_s: float) -> int:
    lat, lon, alt = c.params[4], c.params[5], c.params[6]
    if c.is_int:
        lat, lon = lat * 1e-7, lon * 1e-7
    kin = h.ap.state.last_kin
    if not _finite(lat, lon) or not (-90 <= lat <= 90 and -180 <= lon <= 180) or math.isinf(alt) or kin is None:
        h.rejects["invalid_value"] += 1
        return DENIED
    if c.frame in (mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
        alt = alt + h.origin.alt_m
    n, e, d = h.origin.geodetic_to_ned((lat, lon, alt if math.isfinite(alt) else 0.0)).tolist()
    if not math.isfinite(alt):
        d = kin.pos_ned_m[2]
    return h.ap.reposition(h.ap.clamp_to_fence((n, e, d)), now_s)


def _set_message_interval(h: VehicleHandler, c: Command, now_s: float) -> int:
    msgid, interval = c.params[0], c.params[1]
    if not _finite(msgid, interval):
        h.rejects["invalid_value"] += 1
        return DENIED
    if msgid != int(msgid) or not h.schedule.streamable(int(msgid)):
        return UNSUPPORTED
    return ACCEPTED if h.schedule.set_interval_us(int(msgid), interval, now_s) else DENIED


def _get_message_interval(h: VehicleHandler, c: Command, now_s: float) -> int:
    msgid = c.params[0]
    if not _finite(msgid) or msgid != int(msgid) or not 0 <= msgid < 2**24:
        h.rejects["invalid_value"] += 1
        return DENIED
    h.queue(mavlink.MAVLink_message_interval_message(int(msgid), h.schedule.interval_us(int(msgid))))
    return ACCEPTED


def _request_message(h: VehicleHandler, c: Command, now_s: float) -> int:
    msgid = c.params[0]
    if not _finite(msgid) or msgid != int(msgid):
        h.rejects["invalid_value"] += 1
        return DENIED
    if not h.builder.can_build(int(msgid)):
        return UNSUPPORTED
    h.deferred_requests.append(int(msgid))
    return ACCEPTED


def _request_capabilities(h: VehicleHandler, c: Command, now_s: float) -> int:
    h.deferred_requests.append(mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    return ACCEPTED


def _mission_start(h: VehicleHandler, c: Command, now_s: float) -> int:
    """MISSION_START: param1 the first item (NaN or negative: the current one), as PX4's
    ``Commander::handle_command`` (``VEHICLE_CMD_MISSION_START``: DENIED without a valid mission).
    param2 (last item) is not used, as in PX4."""
    first = c.params[0]
    if math.isinf(first):
        h.rejects["invalid_value"] += 1
        return DENIED
    index = int(first) if math.isfinite(first) and first >= 0 else None
    run = h.ap.mission_run
    if index is not None and run is not None and index >= run.total:
        h.rejects["mission_seq_out_of_range"] += 1
        return DENIED
    result = h.ap.start_mission(index, now_s)
    if result == ACCEPTED:
        h.queue(current_message(h.ap))
    return result


def _set_mission_current(h: VehicleHandler, c: Command, now_s: float) -> int:
    """DO_SET_MISSION_CURRENT: param1 the item to fly next; out of range is DENIED (MAVLink's
    definition of the command)."""
    seq = c.params[0]
    if not _finite(seq) or seq != int(seq) or not h.ap.set_mission_current(int(seq)):
        h.rejects["mission_seq_out_of_range"] += 1
        return DENIED
    h.mission_lists.current_seq = int(seq)
    h.queue(current_message(h.ap))
    return ACCEPTED


def _reboot(h: VehicleHandler, c: Command, now_s: float) -> int:
    return h.ap.request_reboot() if c.params[0] == 1.0 else UNSUPPORTED


HANDLERS: dict[int, Callable[[VehicleHandler, Command, float], int]] = {
    mavlink.MAV_CMD_COMPONENT_ARM_DISARM: _arm_disarm,
    mavlink.MAV_CMD_NAV_TAKEOFF: _takeoff,
    mavlink.MAV_CMD_NAV_LAND: lambda h, c, now: h.ap.land(now),
    mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH: lambda h, c, now: h.ap.return_to_launch(now),
    mavlink.MAV_CMD_NAV_LOITER_UNLIM: lambda h, c, now: h.ap.set_mode(FlightMode.HOLD, now),
    mavlink.MAV_CMD_DO_SET_MODE: _set_mode,
    mavlink.MAV_CMD_DO_REPOSITION: _reposition,
    mavlink.MAV_CMD_SET_MESSAGE_INTERVAL: _set_message_interval,
    mavlink.MAV_CMD_GET_MESSAGE_INTERVAL: _get_message_interval,
    mavlink.MAV_CMD_REQUEST_MESSAGE: _request_message,
    mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: _request_capabilities,
    mavlink.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN: _reboot,
    mavlink.MAV_CMD_MISSION_START: _mission_start,
    mavlink.MAV_CMD_DO_SET_MISSION_CURRENT: _set_mission_current,
}


def execute(h: VehicleHandler, c: Command, now_s: float) -> int:
    """Run one command on vehicle handler ``h``; returns the MAV_RESULT to acknowledge."""
    handler = HANDLERS.get(c.command)
    if handler is None:
        return UNSUPPORTED
    return handler(h, c, now_s)
