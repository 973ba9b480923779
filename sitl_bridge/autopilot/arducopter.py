"""The ArduCopter personality of the simulated autopilot: what ArduCopter does differently
from PX4 for the commands a client sends, on top of the shared flight logic.

Pure logic like :class:`~sitl_bridge.autopilot.autopilot.Autopilot` (no I/O; every call takes
``now_s``); the MAVLink edge is :mod:`.arducopter_handler`, the parameters
:mod:`.arducopter_params`. Frames: local NED metres as the base class.

- Boot mode STABILIZE (``Copter::init_ardupilot``, ``ArduCopter/system.cpp``, sets the
  initial mode to STABILIZE); without RC sticks it hovers as with the throttle at mid-stick.
- Modes (``Copter::set_mode``, ``ArduCopter/mode.cpp``): a mode whose ``init`` fails is
  refused with "Mode change to X failed: ..." and MAV_RESULT_FAILED; GUIDED, LOITER, RTL,
  BRAKE need a position estimate (``Mode::requires_GPS``).
- AUTO (``ModeAuto::init``, ``ArduCopter/mode_auto.cpp``): refused unless the mission holds
  more than item 0 (``mission.num_commands() > 1``: item 0 is home, never flown), and refused
  armed on the ground when the first item flown is not a NAV_TAKEOFF ("Auto: Missing Takeoff
  Cmd"). The mission is flown by the shared AUTO.MISSION code (:mod:`.mission_flight`) from
  item 1 (``AP_Mission::start``, ``AP_MISSION_FIRST_REAL_COMMAND``); a stopped mission resumes
  where it was (``start_or_resume`` with MIS_RESTART 0). MAV_CMD_MISSION_START enters AUTO the
  same way (``GCS_MAVLINK_Copter::handle_command_long_packet``). Not simulated: on the ground
  ArduCopter waits for the pilot's throttle before the takeoff item; here it climbs at once.
- Arming (``AP_Arming_Copter::arm_checks`` / ``mandatory_checks``,
  ``ArduCopter/AP_Arming_Copter.cpp``): the mode must allow arming (``Mode::allows_arming``:
  not RTL, LAND, BRAKE or AUTO here), "Arm: Mode not armable"; with ARMING_CHECK not 0 the
  pre-arm checks must pass ("PreArm: Need 3D Fix" until the GPS is ready); refusals answer
  MAV_RESULT_FAILED (``GCS_MAVLINK::handle_command_component_arm_disarm``).
- Takeoff (``GCS_MAVLINK_Copter::handle_command_long_packet``, MAV_CMD_NAV_TAKEOFF, into
  ``Mode::do_user_takeoff``, ``ArduCopter/takeoff.cpp``): armed, on the ground, in a mode with a
  user takeoff (GUIDED here: ``ModeGuided::do_user_takeoff_start`` in
  ``ArduCopter/mode_guided.cpp``) and param7 metres above home higher than the vehicle; else
  MAV_RESULT_FAILED. The vehicle climbs in GUIDED and stays in GUIDED at the altitude.
- GUIDED (``ArduCopter/mode_guided.cpp``): entering it holds the stopping point; a velocity
  setpoint older than GUID_TIMEOUT is replaced by zero velocity (``ModeGuided::velaccel_control_run``
  with ``ModeGuided::get_timeout_ms``): the vehicle stops and stays in GUIDED, no failsafe and no
  STATUSTEXT, unlike PX4's offboard loss. Position targets never time out.
- Auto-disarm (``Copter::auto_disarm_check``, ``ArduCopter/motors.cpp``): DISARM_DELAY s on the
  ground after arming; landing in LAND/RTL disarms at touchdown (``ModeLand::run``).
- Failsafes: fence breach (``Copter::fence_check``, ``ArduCopter/fence.cpp``) per FENCE_ACTION when
  FENCE_ENABLE is 1 (SmartRTL flown as RTL, BRAKE as BRAKE); GCS failsafe
  (``Copter::failsafe_gcs_check``, ``ArduCopter/events.cpp``): with FS_GCS_ENABLE set, an armed
  vehicle that has heard a ground station once and then nothing for FS_GCS_TIMEOUT seconds
  RTLs (1, 2, 3, 6), lands (4, 5) or brakes (7), "GCS Failsafe" at critical severity.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as mavlink

from sitl_bridge.autopilot import flight_logic as flight
from sitl_bridge.autopilot import mission_flight
from sitl_bridge.autopilot.autopilot import ACCEPTED, NAN, Autopilot, AutopilotConfig
from sitl_bridge.autopilot.kinematics import Guidance, Kinematics
from sitl_bridge.autopilot.modes import FlightMode
from sitl_bridge.autopilot.params import ParamTable
from sitl_bridge.autopilot.setpoints import OffboardSetpoint

FAILED = mavlink.MAV_RESULT_FAILED
#: Modes from which ArduCopter arms (``Mode::allows_arming``) among those simulated.
ARMABLE_MODES = frozenset({FlightMode.MANUAL, FlightMode.OFFBOARD, FlightMode.HOLD, FlightMode.POSITION})
#: Modes whose ``init`` needs a position estimate (``Mode::requires_GPS``).
NEEDS_POSITION = frozenset({FlightMode.OFFBOARD, FlightMode.HOLD, FlightMode.RTL, FlightMode.BRAKE,
                            FlightMode.POSITION, FlightMode.MISSION})
#: FS_GCS_ENABLE -> the mode the GCS failsafe switches to.
GCS_FAILSAFE_MODE = {1: FlightMode.RTL, 2: FlightMode.RTL, 3: FlightMode.RTL, 4: FlightMode.LAND,
                     5: FlightMode.LAND, 6: FlightMode.RTL, 7: FlightMode.BRAKE}
#: FENCE_ACTION -> the mode a breach switches to (0: report only).
FENCE_ACTION_MODE = {1: FlightMode.RTL, 2: FlightMode.LAND, 3: FlightMode.RTL, 4: FlightMode.BRAKE,
                     5: FlightMode.RTL}


def is_velocity_setpoint(setpoint: OffboardSetpoint) -> bool:
    """True if some axis of ``setpoint`` is a velocity (not a position) target."""
    return any(math.isfinite(v) for v in setpoint.vel_ned_m_s) or not all(math.isfinite(p)
                                                                           for p in setpoint.pos_ned_m)


class ArduCopterAutopilot(Autopilot):
    """The simulated ArduCopter (see the module docstring); ``params`` are ArduPilot's."""

    def __init__(self, config: AutopilotConfig, params: ParamTable) -> None:
        super().__init__(config, params)
        self.state.mode = FlightMode.MANUAL
        self.last_gcs_heartbeat_s: float | None = None
        self.gcs_failsafe_active = False

    # ------------------------------------------------------------------ status

    def offboard_signal_ok(self, now_s: float) -> bool:
        """ArduCopter has no offboard-loss failsafe: GUIDED never leaves on its own."""
        return True

    def landed_state(self) -> int:
        s = self.state
        if s.airborne and s.mode == FlightMode.OFFBOARD and s.takeoff_target_ned_m is not None:
            return mavlink.MAV_LANDED_STATE_TAKEOFF
        return super().landed_state()

    def on_gcs_heartbeat(self, now_s: float) -> None:
        """A ground station's HEARTBEAT arrived (``GCS_MAVLINK::handle_heartbeat``)."""
        self.last_gcs_heartbeat_s = now_s
        self.gcs_failsafe_active = False

    # ------------------------------------------------------------------ commands

    def arm(self, now_s: float, force: bool = False) -> int:
        s = self.state
        if s.armed:
            return ACCEPTED
        if s.crashed:
            self.statustext(mavlink.MAV_SEVERITY_CRITICAL, "PreArm: Crashed, reboot required")
            return FAILED
        if not force:
            if s.mode not in ARMABLE_MODES:
                self.statustext(mavlink.MAV_SEVERITY_CRITICAL, "Arm: Mode not armable")
                return FAILED
            if self.params["ARMING_CHECK"] != 0 and not self.is_ready(now_s):
                self.statustext(mavlink.MAV_SEVERITY_CRITICAL, "PreArm: Need 3D Fix")
                return FAILED
        s.armed, s.armed_at_s, s.was_airborne, s.landed_since_s = True, now_s, s.airborne, None
        s.takeoff_target_ned_m = None
        if s.last_kin is not None:
            s.hold_ned_m, s.hold_yaw_rad = s.last_kin.pos_ned_m, s.last_kin.yaw_rad
        return ACCEPTED

    def disarm(self, now_s: float, force: bool = False, reason: str = "") -> int:
        """ArduCopter refuses a disarm in flight unless forced (``AP_Arming_Copter::disarm``)."""
        result = super().disarm(now_s, force, reason)
        return FAILED if result != ACCEPTED else ACCEPTED

    def set_mode(self, mode: FlightMode, now_s: float) -> int:
        """``Copter::set_mode``: refused (FAILED, with the reason) when the mode's init fails."""
        s = self.state
        if mode == s.mode:
            return ACCEPTED
        if mode == FlightMode.TAKEOFF:
            return FAILED  # no such mode in ArduCopter
        if mode in NEEDS_POSITION and not self.is_ready(now_s):
            return self._mode_change_failed(mode, "requires position")
        if mode == FlightMode.MISSION:
            return self.start_mission(None, now_s)
        if mode == FlightMode.POSITION:
            return self._mode_change_failed(mode, "requires RC")  # no sticks in the simulator
        if mode == FlightMode.OFFBOARD:
            s.mode, s.setpoint, s.takeoff_target_ned_m = FlightMode.OFFBOARD, None, None
            s.hold_ned_m = None
            s.hold_yaw_rad = s.last_kin.yaw_rad if s.last_kin else NAN
            return ACCEPTED
        if mode in (FlightMode.HOLD, FlightMode.BRAKE, FlightMode.MANUAL):
            self._enter_hold()
            s.mode = mode
            return ACCEPTED
        if mode == FlightMode.LAND:
            return self.land(now_s)
        if mode == FlightMode.RTL:
            return self.return_to_launch(now_s)
        return FAILED

    def _mode_change_failed(self, mode: FlightMode, why: str) -> int:
        from sitl_bridge.autopilot.mode_wire import wire_name

        self.statustext(mavlink.MAV_SEVERITY_WARNING, f"Mode change to {wire_name(mode, self.config.dialect)} "
                                                      f"failed: {why}")
        return FAILED

    def start_mission(self, first_index: int | None, now_s: float) -> int:
        """AUTO (mode change, or MISSION_START with ``first_index`` its param1): ``ModeAuto::init``
        and ``AP_Mission::start_or_resume`` as the module docstring says; FAILED with
        "Mode change to AUTO failed: ..." when refused."""
        s, run = self.state, self.mission_run
        if not self.is_ready(now_s):
            return self._mode_change_failed(FlightMode.MISSION, "requires position")
        if run is None or run.total <= 1:
            return self._mode_change_failed(FlightMode.MISSION, "initialisation failed")
        first = first_index if first_index is not None and first_index >= 1 else None
        if first is None and (run.current < 1 or run.finished):
            first = 1
        first_command = run.steps[first if first is not None else run.current].command
        if s.armed and not s.airborne and first_command != mavlink.MAV_CMD_NAV_TAKEOFF:
            self.statustext(mavlink.MAV_SEVERITY_CRITICAL, "Auto: Missing Takeoff Cmd")
            return self._mode_change_failed(FlightMode.MISSION, "initialisation failed")
        s.takeoff_target_ned_m = None
        result = super().start_mission(first, now_s)
        return ACCEPTED if result == ACCEPTED else FAILED

    def takeoff(self, alt_amsl_m: float, now_s: float, home_alt_amsl_m: float = 0.0) -> int:
        """NAV_TAKEOFF with param7 ``alt_amsl_m`` read as ArduCopter reads it: metres above home
        (the name is the base class's; ``home_alt_amsl_m`` is not used)."""
        return self.takeoff_above_home(alt_amsl_m, now_s)

    def takeoff_above_home(self, alt_above_home_m: float, now_s: float) -> int:
        """``Mode::do_user_takeoff``: climb in GUIDED to ``alt_above_home_m`` metres above home."""
        s, kin = self.state, self.state.last_kin
        if (kin is None or not s.armed or s.airborne or s.mode != FlightMode.OFFBOARD
                or not math.isfinite(alt_above_home_m)):
            return FAILED
        target_down = self.config.home_ned_m[2] - alt_above_home_m
        if target_down >= kin.pos_ned_m[2]:  # not above the vehicle
            return FAILED
        s.takeoff_target_ned_m = (kin.pos_ned_m[0], kin.pos_ned_m[1], target_down)
        s.setpoint = OffboardSetpoint(s.takeoff_target_ned_m, (NAN, NAN, NAN), s.hold_yaw_rad, NAN)
        s.setpoint_at_s = now_s
        return ACCEPTED

    def land(self, now_s: float) -> int:
        super().land(now_s)
        self.state.takeoff_target_ned_m = None
        return ACCEPTED

    def return_to_launch(self, now_s: float) -> int:
        if not self.is_ready(now_s):
            return self._mode_change_failed(FlightMode.RTL, "requires position")
        super().return_to_launch(now_s)
        self.state.takeoff_target_ned_m = None
        return ACCEPTED

    def reposition(self, target_ned_m: tuple[float, float, float], now_s: float) -> int:
        """DO_REPOSITION is a GUIDED goto in ArduCopter (``GCS_MAVLINK_Copter::handle_command_int_do_reposition``):
        refused outside GUIDED unless param2 asks to switch (not modelled: refused)."""
        s = self.state
        if not s.armed or not s.airborne or s.mode != FlightMode.OFFBOARD:
            return FAILED
        s.setpoint = OffboardSetpoint(target_ned_m, (NAN, NAN, NAN), NAN, NAN)
        s.setpoint_at_s = now_s
        return ACCEPTED

    def on_setpoint(self, setpoint: OffboardSetpoint, now_s: float) -> None:
        """A GUIDED target: the takeoff ends when a client takes over."""
        super().on_setpoint(setpoint, now_s)
        self.state.takeoff_target_ned_m = None

    # ------------------------------------------------------------------ events

    def fence_breach(self, now_s: float, what: str) -> None:
        """``Copter::fence_check``: FENCE_ACTION once per breach, only with FENCE_ENABLE."""
        s = self.state
        if self.params.raw("FENCE_ENABLE") < 1 or not s.armed:  # type: ignore[attr-defined]
            return
        target = FENCE_ACTION_MODE.get(int(self.params.raw("FENCE_ACTION")))  # type: ignore[attr-defined]
        if target is None or s.mode in (target, FlightMode.LAND):
            if now_s - s.fence_warned_at_s >= 5.0:
                s.fence_warned_at_s = now_s
                self.statustext(mavlink.MAV_SEVERITY_WARNING, f"Fence breached: {what}")
            return
        s.fence_warned_at_s = now_s
        self.statustext(mavlink.MAV_SEVERITY_CRITICAL, f"Fence breached: {what}")
        self._switch(target, now_s)

    def _switch(self, mode: FlightMode, now_s: float) -> None:
        if mode == FlightMode.RTL:
            self.return_to_launch(now_s)
        elif mode == FlightMode.LAND:
            self.land(now_s)
        else:
            self._enter_hold()
            self.state.mode = mode

    def _gcs_failsafe(self, now_s: float) -> None:
        action = int(self.params.raw("FS_GCS_ENABLE"))  # type: ignore[attr-defined]
        last = self.last_gcs_heartbeat_s
        if action == 0 or last is None or self.gcs_failsafe_active or not self.state.armed:
            return
        if now_s - last < self.params.raw("FS_GCS_TIMEOUT"):  # type: ignore[attr-defined]
            return
        self.gcs_failsafe_active = True
        self.statustext(mavlink.MAV_SEVERITY_CRITICAL, "GCS Failsafe")
        if not self.state.airborne:
            self.disarm(now_s, reason="GCS failsafe")
            return
        self._switch(GCS_FAILSAFE_MODE[action], now_s)

    # ------------------------------------------------------------------ per tick

    def update(self, kin: Kinematics, now_s: float) -> Guidance:
        """One tick: the GUIDED timeout and the GCS failsafe, then the shared flight logic."""
        s = self.state
        if s.failed:  # motors stopped for good (.vehicle_failure): no GUIDED, no failsafe
            return flight.update(self, kin, now_s)
        stale = now_s - s.setpoint_at_s > max(self.params["COM_OF_LOSS_T"], 0.1)
        if s.mode == FlightMode.OFFBOARD and s.setpoint is not None and is_velocity_setpoint(s.setpoint) and stale:
            s.setpoint, s.hold_ned_m = None, None  # stop: hold the stopping point, still GUIDED
        target = s.takeoff_target_ned_m
        if target is not None and abs(kin.pos_ned_m[2] - target[2]) < flight.ARRIVAL_TOLERANCE_M:
            s.takeoff_target_ned_m = None
        self._gcs_failsafe(now_s)
        guidance = flight.update(self, kin, now_s)
        if not s.armed:
            mission_flight.complete_touchdown(self, now_s)
        return guidance
