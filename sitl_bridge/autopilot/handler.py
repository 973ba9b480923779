"""One vehicle's MAVLink message handling: commands, setpoints, modes, parameters, missions
(the transfer in :mod:`.mission_protocol`, flying in :mod:`.mission_flight`) and time sync.
Replies go to :attr:`VehicleHandler.outbox`; messages that need the current telemetry snapshot
(REQUEST_MESSAGE) wait in :attr:`VehicleHandler.deferred_requests`.

Messages addressed to another system (target_system not 0 and not ours) or to another
component (not 0 and not ours) are ignored and counted in :attr:`VehicleHandler.ignored`.
Bad values are counted in :attr:`VehicleHandler.rejects` and never raise.

A failed vehicle (:mod:`.vehicle_failure`) answers every command but the telemetry requests
with MAV_RESULT_FAILED and ignores setpoints and SET_MODE, each counted in
:attr:`VehicleHandler.ignored` under ``vehicle_failed``.
"""

from __future__ import annotations

import logging
from collections import Counter
from dataclasses import replace

from pymavlink.dialects.v20 import common as mavlink

from sim.geo import GeoOrigin
from sitl_bridge.autopilot import commands
from sitl_bridge.autopilot.autopilot import Autopilot
from sitl_bridge.autopilot.encoders import MessageBuilder
from sitl_bridge.autopilot.geofence import Geofence
from sitl_bridge.autopilot.mission_flight import current_message, steps_from_items
from sitl_bridge.autopilot.mission_items import FENCE, MISSION
from sitl_bridge.autopilot.mission_protocol import MissionLists, MissionProtocol
from sitl_bridge.autopilot.set_mode import px4_set_mode_message
from sitl_bridge.autopilot.setpoints import SetpointRejectedError, parse_local_ned
from sitl_bridge.autopilot.telemetry import StreamSchedule
from sitl_bridge.autopilot.vehicle_failure import REFUSED_RESULT, SERVED_WHILE_FAILED
from sitl_bridge.mavlink.framing import RejectCounters

log = logging.getLogger(__name__)

#: Messages that would fly the vehicle: a failed one ignores them.
FLYING_MESSAGES = frozenset({"SET_POSITION_TARGET_LOCAL_NED", "SET_MODE"})
MISSION_PROTOCOL_MESSAGES = ("MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_REQUEST_INT",
                             "MISSION_REQUEST", "MISSION_REQUEST_LIST", "MISSION_CLEAR_ALL", "MISSION_ACK")


class VehicleHandler:
    """Turns incoming messages of one vehicle into autopilot calls and replies."""

    def __init__(self, ap: Autopilot, schedule: StreamSchedule, builder: MessageBuilder,
                 origin: GeoOrigin) -> None:
        self.ap: Autopilot = ap
        self.schedule, self.builder, self.origin = schedule, builder, origin
        self.sysid, self.compid = ap.config.sysid, ap.config.compid
        self.outbox: list[mavlink.MAVLink_message] = ap.outbox
        self.deferred_requests: list[int] = []
        self.rejects = RejectCounters()
        self.ignored: Counter[str] = Counter()
        self.last_gcs_heartbeat_s: float | None = None
        self.mission_lists = MissionLists()
        self.missions = MissionProtocol(self.mission_lists, self.queue, ap.statustext, self.rejects,
                                        on_stored=self._mission_stored)
        self._next_mission_current_s = 0.0
        self._dispatch = {
            "HEARTBEAT": self._heartbeat,
            "COMMAND_LONG": self._command_long,
            "COMMAND_INT": self._command_int,
            "SET_POSITION_TARGET_LOCAL_NED": self._setpoint,
            "SET_MODE": self._set_mode,
            "SET_GPS_GLOBAL_ORIGIN": self._set_gps_global_origin,
            "PARAM_REQUEST_LIST": self._param_request_list,
            "PARAM_REQUEST_READ": self._param_request_read,
            "PARAM_SET": self._param_set,
            **dict.fromkeys(MISSION_PROTOCOL_MESSAGES, self._mission),
            "MISSION_SET_CURRENT": self._mission_set_current,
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
        if self.ap.state.failed and msg.get_type() in FLYING_MESSAGES and self._for_me(msg):
            self.ignored["vehicle_failed"] += 1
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
        self._ack(msg, self._run_command(commands.Command(msg.command, params), now_s))

    def _command_int(self, msg: mavlink.MAVLink_message, now_s: float) -> None:
        if not self._for_me(msg):
            return
        params = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z)
        command = commands.Command(msg.command, params, is_int=True, frame=msg.frame)
        self._ack(msg, self._run_command(command, now_s))

    def _run_command(self, command: commands.Command, now_s: float) -> int:
        """The MAV_RESULT of ``command``: refused by a failed vehicle unless it only asks for
        telemetry (module docstring), else what the personality does (:meth:`_execute`)."""
        if self.ap.state.failed and command.command not in SERVED_WHILE_FAILED:
            self.ignored["vehicle_failed"] += 1
            return REFUSED_RESULT
        return self._execute(command, now_s)

    def _execute(self, command: commands.Command, now_s: float) -> int:
        """Run ``command`` (PX4 semantics, :mod:`.commands`)."""
        return commands.execute(self, command, now_s)

    def _setpoint(self, msg: mavlink.MAVLink_message, now_s: float) -> None:
        if not self._for_me(msg):
            return
        kin = self.ap.state.last_kin
        pos, yaw = (kin.pos_ned_m, kin.yaw_rad) if kin is not None else ((0.0, 0.0, 0.0), 0.0)
        try:
            setpoint = parse_local_ned(msg, self.ap.to_local(pos), yaw)
        except SetpointRejectedError as exc:
            self.rejects["invalid_value"] += 1
            log.debug("vehicle %d: setpoint rejected: %s", self.sysid, exc)
            return
        origin = self.ap.local_origin_ned_m  # the vehicle's local frame -> the world's
        (north_m, east_m, down_m), (origin_n_m, origin_e_m, origin_d_m) = setpoint.pos_ned_m, origin
        world = (north_m + origin_n_m, east_m + origin_e_m, down_m + origin_d_m)
        self.ap.on_setpoint(replace(setpoint, pos_ned_m=world), now_s)

    def _set_gps_global_origin(self, msg: mavlink.MAVLink_message, now_s: float) -> None:
        """SET_GPS_GLOBAL_ORIGIN: as PX4's ``MavlinkReceiver::handle_message_set_gps_global_origin``
        (only for this system id, answered with GPS_GLOBAL_ORIGIN); the origin moves unless in
        the air (:meth:`Autopilot.set_local_origin`). A latitude, longitude or altitude that is
        no place is refused and counted."""
        if msg.target_system != self.sysid:
            self.ignored["other_system"] += 1
            return
        lat, lon, alt = msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0 and -1000.0 <= alt <= 10000.0):
            self.rejects["invalid_value"] += 1
        elif not self.ap.set_local_origin(tuple(self.origin.geodetic_to_ned((lat, lon, alt)).tolist())):
            self.rejects["origin_in_air"] += 1
        self.deferred_requests.append(mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN)

    def _set_mode(self, msg: mavlink.MAVLink_message, now_s: float) -> None:
        """SET_MODE: PX4's DO_SET_MODE of its fields, acknowledged (:mod:`~sitl_bridge.autopilot.set_mode`)."""
        if msg.target_system not in (0, self.sysid):
            self.ignored["other_system"] += 1
            return
        result = px4_set_mode_message(self, msg.base_mode, msg.custom_mode, now_s)
        # PX4 runs it as VEHICLE_CMD_DO_SET_MODE and mavlink_main sends Commander's ack of that command
        self.queue(mavlink.MAVLink_command_ack_message(mavlink.MAV_CMD_DO_SET_MODE, result, 0, 0,
                                                       msg.get_srcSystem(), msg.get_srcComponent()))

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

    # ------------------------------------------------------------------ missions

    def _mission(self, msg: mavlink.MAVLink_message, now_s: float) -> None:
        """Mission-protocol messages; PX4 takes them for its own component, the mission
        planner's (190) or all (``CHECK_SYSID_COMPID_MISSION`` in ``mavlink_mission.cpp``)."""
        if msg.target_system not in (0, self.sysid):
            self.ignored["other_system"] += 1
        elif msg.target_component not in (0, self.compid, mavlink.MAV_COMP_ID_MISSIONPLANNER):
            self.ignored["other_component"] += 1
        else:
            self.missions.handle(msg, now_s)

    def _mission_stored(self, mission_type: int) -> None:
        """A list changed: the mission is flown from it, the fence list becomes the geofence."""
        items = self.mission_lists.items[mission_type]
        if mission_type == MISSION:
            self.ap.load_mission(steps_from_items(items, self._to_ned), self.mission_lists.current_seq)
            self._next_mission_current_s = 0.0  # MISSION_CURRENT at the next tick
        elif mission_type == FENCE:
            self.ap.geofence = Geofence.from_items(items, self._to_north_east)

    def _to_ned(self, lat_deg: float, lon_deg: float, alt_m: float, relative: bool) -> tuple[float, float, float]:
        """Geodetic (alt AMSL, or above home when ``relative``) -> world NED metres."""
        home_alt_m = self.origin.alt_m - self.ap.config.home_ned_m[2]
        amsl = alt_m + home_alt_m if relative else alt_m
        n, e, d = self.origin.geodetic_to_ned((lat_deg, lon_deg, amsl)).tolist()
        return n, e, d

    def _to_north_east(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        n, e, _ = self._to_ned(lat_deg, lon_deg, 0.0, True)
        return n, e

    def _mission_set_current(self, msg: mavlink.MAVLink_message, now_s: float) -> None:
        """MISSION_SET_CURRENT (``MavlinkMissionManager::handle_mission_set_current``)."""
        if not self._for_me(msg):
            return
        if self.ap.set_mission_current(msg.seq):
            self.mission_lists.current_seq = msg.seq
            self.queue(current_message(self.ap))
        else:
            self.rejects["mission_seq_out_of_range"] += 1
            self.ap.statustext(mavlink.MAV_SEVERITY_CRITICAL, "WPM: WP CURR CMD: Not in list")

    def tick(self, now_s: float) -> None:
        """Per-tick protocol work: mission transfer retries and timeouts, and MISSION_CURRENT
        once a second while a mission is stored (PX4's slow-rate MISSION_CURRENT)."""
        self.missions.tick(now_s)
        if self.ap.mission_run is not None and now_s >= self._next_mission_current_s:
            self._next_mission_current_s = now_s + 1.0
            self.queue(current_message(self.ap))

    def _timesync(self, msg: mavlink.MAVLink_message, now_s: float) -> None:
        if msg.tc1 == 0:
            self.queue(mavlink.MAVLink_timesync_message(int(now_s * 1e9), msg.ts1))

    def _ping(self, msg: mavlink.MAVLink_message, now_s: float) -> None:
        if msg.target_system == 0 and msg.target_component == 0:  # a request, not a reply
            self.queue(mavlink.MAVLink_ping_message(msg.time_usec, msg.seq, msg.get_srcSystem(),
                                                    msg.get_srcComponent()))
