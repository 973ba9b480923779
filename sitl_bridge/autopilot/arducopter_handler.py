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
- DO_SET_MODE / SET_MODE with an unknown mode number: MAV_RESULT_FAILED
  (``GCS_MAVLINK::_set_mode_common`` returns FAILED when ``AP_Vehicle::set_mode`` refuses), with
  "Mode change to N failed: unknown mode" as ``Copter::set_mode`` says.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink

from sitl_bridge.autopilot import commands
from sitl_bridge.autopilot.arducopter import ArduCopterAutopilot
from sitl_bridge.autopilot.handler import VehicleHandler
from sitl_bridge.autopilot.mode_wire import mode_from_custom_mode, mode_from_set_mode
from sitl_bridge.autopilot.modes import FlightMode
from sitl_bridge.autopilot.telemetry import HEARTBEAT, StreamSchedule
from sitl_bridge.mavlink.dialects.ardupilot import DATA_STREAM_MESSAGES

FAILED = mavlink.MAV_RESULT_FAILED


class ArduCopterStreamSchedule(StreamSchedule):
    """Every stream but HEARTBEAT off until asked for (see the module docstring)."""

    def __init__(self, heartbeat_interval_s: float = 1.0, start_s: float = 0.0) -> None:
        super().__init__(heartbeat_interval_s, start_s)
        self._default_s = {msgid: (interval if msgid == HEARTBEAT else None)
                           for msgid, interval in self._default_s.items()}
        self.interval_s = dict(self._default_s)

    def set_rate_hz(self, msgid: int, rate_hz: float, now_s: float) -> None:
        """REQUEST_DATA_STREAM's rate for one message: 0 stops it."""
        self.set_interval_us(msgid, 1e6 / rate_hz if rate_hz > 0 else -1, now_s)


def _set_mode(h: VehicleHandler, c: commands.Command, now_s: float) -> int:
    mode = mode_from_set_mode(c.params[1], c.params[2], h.ap.config.dialect)
    if mode is None:
        h.rejects["invalid_value"] += 1
        h.ap.statustext(mavlink.MAV_SEVERITY_WARNING, f"Mode change to {c.params[1]:g} failed: unknown mode")
        return FAILED
    return h.ap.set_mode(mode, now_s)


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
        mode = mode_from_custom_mode(msg.custom_mode, self.ap.config.dialect)
        if mode is None:
            self.rejects["invalid_value"] += 1
            self.ap.statustext(mavlink.MAV_SEVERITY_WARNING, f"Mode change to {msg.custom_mode} failed: unknown mode")
            return
        self.ap.set_mode(mode, now_s)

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
