"""One vehicle's MAVLink message handling: commands, setpoints, modes, parameters, missions
and time sync. Replies go to :attr:`VehicleHandler.outbox`; messages that need the current
telemetry snapshot (REQUEST_MESSAGE) wait in :attr:`VehicleHandler.deferred_requests`.

Messages addressed to another system (target_system not 0 and not ours) or to another
component (not 0 and not ours) are ignored and counted in :attr:`VehicleHandler.ignored`.
Bad values are counted in :attr:`VehicleHandler.rejects` and never raise.
"""

from __future__ import annotations

import logging
from collections import Counter

from pymavlink.dialects.v20 import common as mavlink

from sim.geo import GeoOrigin
from sitl_bridge.autopilot import commands
from sitl_bridge.autopilot.autopilot import Autopilot
from sitl_bridge.autopilot.encoders import MessageBuilder
from sitl_bridge.autopilot.mode_wire import mode_from_custom_mode
from sitl_bridge.autopilot.setpoints import SetpointRejectedError, parse_local_ned
from sitl_bridge.autopilot.telemetry import StreamSchedule
from sitl_bridge.mavlink.framing import RejectCounters

log = logging.getLogger(__name__)

MISSION_TYPES = (mavlink.MAV_MISSION_TYPE_MISSION, mavlink.MAV_MISSION_TYPE_FENCE, mavlink.MAV_MISSION_TYPE_RALLY)


class VehicleHandler:
    """Turns incoming messages of one vehicle into autopilot calls and replies."""

    def __init__(self, ap: Autopilot, schedule: StreamSchedule, builder: MessageBuilder,
                 origin: GeoOrigin) -> None:
        self.ap, self.schedule, self.builder, self.origin = ap, schedule, builder, origin
        self.sysid, self.compid = ap.config.sysid, ap.config.compid
        self.outbox: list[mavlink.MAVLink_message] = ap.outbox
        self.deferred_requests: list[int] = []
        self.rejects = RejectCounters()
        self.ignored: Counter[str] = Counter()
        self.last_gcs_heartbeat_s: float | None = None
        self._dispatch = {
            "HEARTBEAT": self._heartbeat,
            "COMMAND_LONG": self._command_long,
            "COMMAND_INT": self._command_int,
            "SET_POSITION_TARGET_LOCAL_NED": self._setpoint,
            "SET_MODE": self._set_mode,
            "PARAM_REQUEST_LIST": self._param_request_list,
            "PARAM_REQUEST_READ": self._param_request_read,
            "PARAM_SET": self._param_set,
            "MISSION_REQUEST_LIST": self._mission_request_list,
            "MISSION_COUNT": self._mission_count,
            "MISSION_CLEAR_ALL": self._mission_clear_all,
            "MISSION_REQUEST_INT": self._mission_request,
            "MISSION_REQUEST": self._mission_request,
            "TIMESYNC": self._timesync,
            "PING": self._ping,
        }

    def queue(self, msg: mavlink.MAVLink_message) -> None:
        self.outbox.append(msg)

    def handle(self, msg: mavlink.MAVLink_message, now_s: float) -> None:
        """Handle one decoded message; never raises."""
        handler = self._dispatch.get(msg.get_type())
        if handler is None:
            self.ignored[msg.get_type()] += 1
            return
        try:
            handler(msg, now_s)
        except Exception:
            self.rejects["handler_error"] += 1
            log.debug("vehicle %d: handling %s failed", self.sysid, msg.get_type(), exc_info=True)

    def _for_me(self, msg: mavlink.MAVLink_message) -> bool:
        target_system = getattr(msg, "target_system", 0)
        if target_system not in (0, self.sysid):
            self.ignored["other_system"] += 1
            return False
        if getattr(msg, "target_component", 0) not in (0, self.compid):
            self.ignored["other_component"] += 1
            return False
        return True

    def _heartbeat(self, msg: mavlink.MAVLink_message, now_s: float) -> None:
        if msg.type == mavlink.MAV_TYPE_GCS:
            self.last_gcs_heartbeat_s = now_s

    def _ack(self, msg: mavlink.MAVLink_message, result: int) -> None:
        self.queue(mavlink.MAVLink_command_ack_message(msg.command, result, 0, 0, msg.get_srcSystem(),
                                                       msg.get_srcComponent()))

    def _command_long(self, msg: mavlink.MAVLink_message, now_s: float) -> None:
        if not self._for_me(msg):
            return
        params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
        self._ack(msg, commands.execute(self, commands.Command(msg.command, params), now_s))

    def _command_int(self, msg: mavlink.MAVLink_message, now_s: float) -> None:
        if not self._for_me(msg):
            return
        params = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z)
        command = commands.Command(msg.command, params, is_int=True, frame=msg.frame)
        self._ack(msg, commands.execute(self, command, now_s))

    def _setpoint(self, msg: mavlink.MAVLink_message, now_s: float) -> None:
        if not self._for_me(msg):
            return
        kin = self.ap.state.last_kin
        pos, yaw = (kin.pos_ned_m, kin.yaw_rad) if kin is not None else ((0.0, 0.0, 0.0), 0.0)
        try:
            setpoint = parse_local_ned(msg, pos, yaw)
        except SetpointRejectedError as exc:
            self.rejects["invalid_value"] += 1
            log.debug("vehicle %d: setpoint rejected: %s", self.sysid, exc)
            return
        self.ap.on_setpoint(setpoint, now_s)

    def _set_mode(self, msg: mavlink.MAVLink_message, now_s: float) -> None:
        if msg.target_system not in (0, self.sysid):
            self.ignored["other_system"] += 1
            return
        mode = mode_from_custom_mode(msg.custom_mode, self.ap.config.dialect)
        if mode is None or not msg.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            self.rejects["invalid_value"] += 1
            return
        self.ap.set_mode(mode, now_s)

    def _param_request_list(self, msg: mavlink.MAVLink_message, now_s: float) -> None:
        if self._for_me(msg):
            self.outbox.extend(self.ap.params.value_message(i) for i in range(len(self.ap.params)))

    def _param_request_read(self, msg: mavlink.MAVLink_message, now_s: float) -> None:
        if not self._for_me(msg):
            return
        params = self.ap.params
        index = params.index_of(str(msg.param_id)) if msg.param_index == -1 else msg.param_index
        if index is None or not 0 <= index < len(params):
            self.ignored["unknown_param"] += 1
            return
        self.queue(params.value_message(index))

    def _param_set(self, msg: mavlink.MAVLink_message, now_s: float) -> None:
        if not self._for_me(msg):
            return
        params = self.ap.params
        refused_before = params.refused
        index = params.apply_param_set(str(msg.param_id), msg.param_value, msg.param_type)
        if index is None:
            self.ignored["unknown_param"] += 1
            return
        if params.refused != refused_before:
            self.rejects["invalid_value"] += 1
            self.ap.statustext(mavlink.MAV_SEVERITY_WARNING, f"Param {msg.param_id}: value refused")
        self.queue(params.value_message(index))

    def _mission_reply_target(self, msg: mavlink.MAVLink_message) -> tuple[int, int]:
        return msg.get_srcSystem(), msg.get_srcComponent()

    def _mission_request_list(self, msg: mavlink.MAVLink_message, now_s: float) -> None:
        if not self._for_me(msg):
            return
        sysid, compid = self._mission_reply_target(msg)
        if msg.mission_type not in MISSION_TYPES:
            self.queue(mavlink.MAVLink_mission_ack_message(sysid, compid, mavlink.MAV_MISSION_UNSUPPORTED,
                                                           msg.mission_type))
            return
        self.queue(mavlink.MAVLink_mission_count_message(sysid, compid, 0, msg.mission_type))

    def _mission_count(self, msg: mavlink.MAVLink_message, now_s: float) -> None:
        if not self._for_me(msg):
            return
        sysid, compid = self._mission_reply_target(msg)
        result = mavlink.MAV_MISSION_ACCEPTED if msg.count == 0 else mavlink.MAV_MISSION_UNSUPPORTED
        self.queue(mavlink.MAVLink_mission_ack_message(sysid, compid, result, msg.mission_type))

    def _mission_clear_all(self, msg: mavlink.MAVLink_message, now_s: float) -> None:
        if not self._for_me(msg):
            return
        sysid, compid = self._mission_reply_target(msg)
        self.queue(mavlink.MAVLink_mission_ack_message(sysid, compid, mavlink.MAV_MISSION_ACCEPTED,
                                                       msg.mission_type))

    def _mission_request(self, msg: mavlink.MAVLink_message, now_s: float) -> None:
        if not self._for_me(msg):
            return
        sysid, compid = self._mission_reply_target(msg)
        self.queue(mavlink.MAVLink_mission_ack_message(sysid, compid, mavlink.MAV_MISSION_INVALID_SEQUENCE,
                                                       msg.mission_type))

    def _timesync(self, msg: mavlink.MAVLink_message, now_s: float) -> None:
        if msg.tc1 == 0:
            self.queue(mavlink.MAVLink_timesync_message(int(now_s * 1e9), msg.ts1))

    def _ping(self, msg: mavlink.MAVLink_message, now_s: float) -> None:
        if msg.target_system == 0 and msg.target_component == 0:  # a request, not a reply
            self.queue(mavlink.MAVLink_ping_message(msg.time_usec, msg.seq, msg.get_srcSystem(),
                                                    msg.get_srcComponent()))
