"""The MAVLink edge of the simulated ArduCopter: what its message handling does unlike PX4's
(:class:`~sitl_bridge.autopilot.handler.VehicleHandler` does the rest).

- Streams (:class:`ArduCopterStreamSchedule`): nothing but HEARTBEAT until a client asks, as
  ArduPilot SITL with its SRn_* stream rates at 0 (``GCS_MAVLINK_Parameters`` in
  ``ArduCopter/GCS_Mavlink.cpp``); clients ask with REQUEST_DATA_STREAM (MAVProxy, Mission
  Planner) or SET_MESSAGE_INTERVAL (MAVSDK, the agent's pymavlink link).
- REQUEST_DATA_STREAM (``GCS_MAVLINK::handle_request_data_stream``,
  ``libraries/GCS_MAVLink/GCS_Common.cpp``): ``req_message_rate`` Hz for every message of the
  group (:data:`~sitl_bridge.mavlink.dialects.ardupilot.DATA_STREAM_MESSAGES`), all groups for
  MAV_DATA_STREAM_ALL; ``start_stop`` 0 stops them. No reply message.
- SET_POSITION_TARGET_LOCAL_NED is obeyed in GUIDED only (``GCS_MAVLINK_Copter::handle_message``:
  "exit if vehicle is not in Guided mode"); elsewhere it is dropped, counted as ``not_guided``.
- A ground station's HEARTBEAT feeds the GCS failsafe (FS_GCS_ENABLE).
- DO_SET_MODE / SET_MODE: ``GCS_MAVLINK::_set_mode_common``
  (:func:`~sitl_bridge.autopilot.set_mode.ardupilot_set_mode`): custom modes only (param1 /
  ``base_mode`` with MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, else DENIED), an unknown mode number
  FAILED with "Mode change to N failed: unknown mode" as ``Copter::set_mode`` says; SET_MODE is
  answered with a COMMAND_ACK for command 11 (``GCS_MAVLINK::handle_set_mode``).
"""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink

from sitl_bridge.autopilot import commands
from sitl_bridge.autopilot.arducopter import ArduCopterAutopilot
from sitl_bridge.autopilot.handler import VehicleHandler
from sitl_bridge.autopilot.modes import FlightMode
from sitl_bridge.autopilot.set_mode import ardupilot_set_mode
from sitl_bridge.autopilot.telemetry import HEARTBEAT, StreamSchedule
from sitl_bridge.mavlink.dialects.ardupilot import DATA_STREAM_MESSAGES

FAILED = mavlink.MAV_RESULT_FAILED


class ArduCopterStreamSchedule(StreamSchedule):
    """Every stream but HEARTBEAT off until asked for (see the module docstring). ArduPilot does
    not scale its streams to a serial line's baud rate as PX4 does: ``GCS_MAVLINK::update_send``
    sends what the client asked for while the port has room (``HAVE_PAYLOAD_SPACE`` /
    ``comm_get_txspace``, ``libraries/GCS_MAVLink/GCS_Common.cpp``), so here a slow line keeps
    the requested rates and drops what its queue cannot hold."""

    scales_to_data_rate = False

    def __init__(self, heartbeat_interval_s: float = 1.0, start_s: float = 0.0) -> None:
        super().__init__(heartbeat_interval_s, start_s)
        self._default_s = {msgid: (interval if msgid == HEARTBEAT else None)
                           for msgid, interval in self._default_s.items()}
        self.interval_s = dict(self._default_s)

    def set_rate_hz(self, msgid: int, rate_hz: float, now_s: float) -> None:
        """REQUEST_DATA_STREAM's rate for one message: 0 stops it."""
        self.set_interval_us(msgid, 1e6 / rate_hz if rate_hz > 0 else -1, now_s)


def _set_mode(h: VehicleHandler, c: commands.Command, now_s: float) -> int:
    return ardupilot_set_mode(h, c.params[0], c.params[1], now_s)


#: Commands ArduCopter answers unlike PX4 (the others go to :data:`commands.HANDLERS`).
ARDUCOPTER_COMMANDS = {mavlink.MAV_CMD_DO_SET_MODE: _set_mode}


class ArduCopterHandler(VehicleHandler):
    """:class:`VehicleHandler` with ArduCopter's differences (module docstring)."""

    def __init__(self, ap: ArduCopterAutopilot, schedule: StreamSchedule, *args, **kwargs) -> None:
        super().__init__(ap, schedule, *args, **kwargs)
        self.ap: ArduCopterAutopilot = ap
        self._dispatch["REQUEST_DATA_STREAM"] = self._request_data_stream

    def _heartbeat(self, msg: mavlink.MAVLink_message, now_s: float) -> None:
        super()._heartbeat(msg, now_s)
        if msg.type == mavlink.MAV_TYPE_GCS:
            self.ap.on_gcs_heartbeat(now_s)

    def _execute(self, command: commands.Command, now_s: float) -> int:
        special = ARDUCOPTER_COMMANDS.get(command.command)
        return special(self, command, now_s) if special is not None else commands.execute(self, command, now_s)

    def _set_mode(self, msg: mavlink.MAVLink_message, now_s: float) -> None:
        if msg.target_system not in (0, self.sysid):
            self.ignored["other_system"] += 1
            return
        result = ardupilot_set_mode(self, float(msg.base_mode), float(msg.custom_mode), now_s)
        self.queue(mavlink.MAVLink_command_ack_message(mavlink.MAVLINK_MSG_ID_SET_MODE, result, 0, 0,
                                                       msg.get_srcSystem(), msg.get_srcComponent()))

    def _setpoint(self, msg: mavlink.MAVLink_message, now_s: float) -> None:
        if self.ap.state.mode != FlightMode.OFFBOARD:
            if self._for_me(msg):
                self.ignored["not_guided"] += 1
            return
        super()._setpoint(msg, now_s)

    def _request_data_stream(self, msg: mavlink.MAVLink_message, now_s: float) -> None:
        if not self._for_me(msg):
            return
        schedule = self.schedule
        if not isinstance(schedule, ArduCopterStreamSchedule):
            return
        rate_hz = float(msg.req_message_rate) if msg.start_stop else 0.0
        if msg.req_stream_id == mavlink.MAV_DATA_STREAM_ALL:
            groups = list(DATA_STREAM_MESSAGES.values())
        else:
            groups = [DATA_STREAM_MESSAGES.get(msg.req_stream_id, ())]
        for group in groups:
            for msgid in group:
                schedule.set_rate_hz(msgid, rate_hz, now_s)
