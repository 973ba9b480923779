"""One vehicle's PX4-like state machine: arming, modes, flight logic and failsafes.

Pure logic, no sockets, no clock: every call takes ``now_s``, the simulated seconds since
boot. Each tick the server hands :meth:`Autopilot.update` the vehicle's kinematics and
gets back a :class:`Guidance` (what the controller should fly); messages the autopilot
wants sent (STATUSTEXT) go to :attr:`Autopilot.outbox`.

Frames: local NED metres around the world origin; ``home_ned_m`` is where this vehicle
started, on the ground. What the vehicle calls its local frame on the wire (LOCAL_POSITION_NED,
HOME_POSITION x/y/z, SET_POSITION_TARGET_LOCAL_NED) is the world frame moved by
:attr:`Autopilot.local_origin_ned_m`, the world NED point of its estimator's origin.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink

from sitl_bridge.autopilot import flight_logic as flight
from sitl_bridge.autopilot.geofence import Geofence
from sitl_bridge.autopilot.kinematics import Guidance, Kinematics
from sitl_bridge.autopilot.mission_flight import MissionRun, MissionStep
from sitl_bridge.autopilot.modes import FlightMode
from sitl_bridge.autopilot.params import ParamTable
from sitl_bridge.autopilot.setpoints import OffboardSetpoint
from sitl_bridge.autopilot.vehicle_failure import FAILURE_SEVERITY, FAILURE_TEXT
from sitl_bridge.mavlink.dialects import PX4, Dialect

NAN = math.nan
ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
DENIED = mavlink.MAV_RESULT_DENIED
TEMPORARILY_REJECTED = mavlink.MAV_RESULT_TEMPORARILY_REJECTED
FAILED = mavlink.MAV_RESULT_FAILED

LANDED_ON_GROUND = mavlink.MAV_LANDED_STATE_ON_GROUND
LANDED_IN_AIR = mavlink.MAV_LANDED_STATE_IN_AIR
LANDED_TAKEOFF = mavlink.MAV_LANDED_STATE_TAKEOFF
LANDED_LANDING = mavlink.MAV_LANDED_STATE_LANDING


@dataclass
class AutopilotConfig:
    """Fixed facts of one vehicle: MAVLink ids, where it starts, when it is ready, the
    dialect its MAVLink edge speaks (modes on the wire, HEARTBEAT identity) and where its local
    frame's origin is at boot (world NED m; PX4: where the estimator started)."""

    sysid: int
    home_ned_m: tuple[float, float, float]
    home_yaw_rad: float = 0.0
    ready_after_s: float = 1.0
    compid: int = 1
    fence_min_ned_m: tuple[float, float, float] = (-math.inf, -math.inf, -math.inf)
    fence_max_ned_m: tuple[float, float, float] = (math.inf, math.inf, math.inf)
    dialect: Dialect = PX4
    local_origin_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass
class FlightState:
    """The mutable part: mode, arming, phase timers and the current targets."""

    mode: FlightMode = FlightMode.HOLD
    armed: bool = False
    crashed: bool = False
    failed: bool = False  # a planned vehicle failure (:mod:`.vehicle_failure`): motors stopped for good
    failed_at_s: float | None = None
    airborne: bool = False
    was_airborne: bool = False
    armed_at_s: float = 0.0
    landed_since_s: float | None = None
    hold_ned_m: tuple[float, float, float] | None = None
    hold_yaw_rad: float = NAN
    takeoff_target_ned_m: tuple[float, float, float] | None = None
    land_xy_ned_m: tuple[float, float] | None = None
    rtl_phase: str = "climb"
    rtl_target_ned_m: tuple[float, float, float] | None = None
    setpoint: OffboardSetpoint | None = None
    setpoint_at_s: float = -math.inf
    reboot_requested: bool = False
    fence_warned_at_s: float = -math.inf
    last_kin: Kinematics | None = None
    texts: list[str] = field(default_factory=list)


class Autopilot:
    """A PX4-like multicopter autopilot for one vehicle (no I/O)."""

    def __init__(self, config: AutopilotConfig, params: ParamTable) -> None:
        self.config = config
        self.params = params
        self.state = FlightState()
        self.outbox: list[mavlink.MAVLink_message] = []
        self.boots = 1
        # kept across reboots, as PX4 keeps them in its dataman storage
        self.mission_run: MissionRun | None = None
        self.geofence = Geofence()
        self.local_origin_ned_m = config.local_origin_ned_m

    def to_local(self, world_ned_m: tuple[float, float, float]) -> tuple[float, float, float]:
        """A world NED point (m) in this vehicle's local frame."""
        o = self.local_origin_ned_m
        return (world_ned_m[0] - o[0], world_ned_m[1] - o[1], world_ned_m[2] - o[2])

    def set_local_origin(self, origin_ned_m: tuple[float, float, float]) -> bool:
        """SET_GPS_GLOBAL_ORIGIN: move the local frame's origin (world NED m). As PX4's EKF2
        (``src/modules/ekf2/EKF2.cpp``, ``EKF2::Run``, ``VEHICLE_CMD_SET_GPS_GLOBAL_ORIGIN``) only
        while not in the air; False when refused."""
        if self.state.airborne:
            return False
        self.local_origin_ned_m = origin_ned_m
        return True

    # ------------------------------------------------------------------ status

    def is_ready(self, now_s: float) -> bool:
        """GPS fix, estimator and home are up (PX4's pre-arm checks would pass); never for a
        crashed or failed vehicle."""
        return now_s >= self.config.ready_after_s and not self.state.crashed and not self.state.failed

    @property
    def out_of_action(self) -> bool:
        """Crashed or failed: it flies no more, its radar sees nothing."""
        return self.state.crashed or self.state.failed

    @property
    def in_air(self) -> bool:
        return self.state.airborne

    def landed_state(self) -> int:
        s = self.state
        if not s.airborne:
            return LANDED_ON_GROUND
        if s.mode == FlightMode.TAKEOFF:
            return LANDED_TAKEOFF
        if s.mode == FlightMode.LAND or (s.mode == FlightMode.RTL and s.rtl_phase == "land"):
            return LANDED_LANDING
        return LANDED_IN_AIR

    def statustext(self, severity: int, text: str) -> None:
        """Queue a STATUSTEXT (at most 50 characters, as the message holds)."""
        self.state.texts.append(text)
        self.outbox.append(mavlink.MAVLink_statustext_message(severity, text[:50].encode(), 0, 0))

    def offboard_signal_ok(self, now_s: float) -> bool:
        """A setpoint arrived less than COM_OF_LOSS_T ago (PX4 offboardCheck)."""
        return now_s - self.state.setpoint_at_s < self.params["COM_OF_LOSS_T"]

    # ------------------------------------------------------------------ commands

    def arm(self, now_s: float, force: bool = False) -> int:
        s = self.state
        if s.armed:
            return ACCEPTED
        if s.crashed:
            self.statustext(mavlink.MAV_SEVERITY_CRITICAL, "Arming denied: crashed, reboot required")
            return TEMPORARILY_REJECTED
        if not force and not self.is_ready(now_s):
            self.statustext(mavlink.MAV_SEVERITY_CRITICAL, "Arming denied: system not ready")
            return TEMPORARILY_REJECTED
        if not force and s.mode == FlightMode.OFFBOARD and not self.offboard_signal_ok(now_s):
            self.statustext(mavlink.MAV_SEVERITY_CRITICAL, "Arming denied: no offboard signal")
            return TEMPORARILY_REJECTED
        s.armed, s.armed_at_s, s.was_airborne, s.landed_since_s = True, now_s, s.airborne, None
        if s.last_kin is not None and s.mode == FlightMode.HOLD:
            s.hold_ned_m, s.hold_yaw_rad = s.last_kin.pos_ned_m, s.last_kin.yaw_rad
        self.statustext(mavlink.MAV_SEVERITY_INFO, "Armed")
        return ACCEPTED

    def disarm(self, now_s: float, force: bool = False, reason: str = "") -> int:
        s = self.state
        if not s.armed:
            return ACCEPTED
        if s.airborne and not force:
            self.statustext(mavlink.MAV_SEVERITY_CRITICAL, "Disarming denied: not landed")
            return TEMPORARILY_REJECTED
        s.armed, s.landed_since_s = False, None
        self.statustext(mavlink.MAV_SEVERITY_INFO, f"Disarmed{': ' + reason if reason else ''}")
        return ACCEPTED

    def set_mode(self, mode: FlightMode, now_s: float) -> int:
        """DO_SET_MODE / SET_MODE: switch if PX4 would allow it."""
        s = self.state
        if mode == s.mode:
            return ACCEPTED
        if mode == FlightMode.OFFBOARD:
            if not self.offboard_signal_ok(now_s):
                self.statustext(mavlink.MAV_SEVERITY_CRITICAL, "Switching to Offboard denied: no setpoints")
                return TEMPORARILY_REJECTED
        elif mode == FlightMode.HOLD:
            self._enter_hold()
            return ACCEPTED
        elif mode == FlightMode.TAKEOFF:
            return self.takeoff(NAN, now_s)
        elif mode == FlightMode.LAND:
            return self.land(now_s)
        elif mode == FlightMode.RTL:
            return self.return_to_launch(now_s)
        elif mode == FlightMode.POSITION:
            self.statustext(mavlink.MAV_SEVERITY_CRITICAL, "Position mode denied: no manual control")
            return TEMPORARILY_REJECTED
        elif mode == FlightMode.MISSION:
            return self.start_mission(None, now_s)
        s.mode = mode
        return ACCEPTED

    # ------------------------------------------------------------------ missions

    def load_mission(self, steps: tuple[MissionStep, ...], current_index: int = 0) -> None:
        """A new mission list (empty clears it); Mission mode without one holds."""
        self.mission_run = MissionRun(steps, current=min(current_index, max(len(steps) - 1, 0))) if steps else None
        if self.state.mode == FlightMode.MISSION and self.mission_run is None:
            self._enter_hold()

    def start_mission(self, first_index: int | None, now_s: float) -> int:
        """Mission mode (DO_SET_MODE) or MAV_CMD_MISSION_START (``first_index`` its param1):
        refused without a mission, as PX4's Commander (``VEHICLE_CMD_MISSION_START``) and mode
        checks do; a finished mission starts over from its first item."""
        run = self.mission_run
        if run is None:
            self.statustext(mavlink.MAV_SEVERITY_CRITICAL, "Mission denied: no mission")
            return TEMPORARILY_REJECTED if first_index is None else DENIED
        if first_index is not None:
            run.restart_at(first_index)
        elif run.finished:
            run.restart_at(0)
        self.state.mode, self.state.hold_ned_m = FlightMode.MISSION, None
        return ACCEPTED

    def set_mission_current(self, index: int) -> bool:
        """DO_SET_MISSION_CURRENT / MISSION_SET_CURRENT: fly item ``index`` next; False if
        there is no such item."""
        run = self.mission_run
        if run is None or not 0 <= index < run.total:
            return False
        run.restart_at(index)
        return True

    def takeoff(self, alt_amsl_m: float, now_s: float, home_alt_amsl_m: float = 0.0) -> int:
        """NAV_TAKEOFF: switch to Takeoff and climb to ``alt_amsl_m`` (m AMSL), then Hold.

        As PX4's ``Takeoff::set_takeoff_position`` (``src/modules/navigator/takeoff.cpp``): the
        lowest target is home + MIS_TAKEOFF_ALT; a NaN altitude takes it with an info
        STATUSTEXT "Using minimum takeoff altitude: 2.50 m", a finite one more than 0.1 m below
        it is raised to it with the same text as critical; a vehicle already higher stays at
        its altitude ("Already higher than takeoff altitude"). The mode change itself is all
        PX4's Commander does (``Commander::handle_command``, ``VEHICLE_CMD_NAV_TAKEOFF``): it is
        accepted while disarmed too, and the climb starts once armed.
        """
        s = self.state
        kin = s.last_kin
        if kin is None or s.crashed:
            return TEMPORARILY_REJECTED
        s.takeoff_target_ned_m = self.takeoff_target(alt_amsl_m, kin.pos_ned_m, home_alt_amsl_m)
        s.mode = FlightMode.TAKEOFF
        self.statustext(mavlink.MAV_SEVERITY_INFO, "Takeoff detected" if s.airborne else "Takeoff")
        return ACCEPTED

    def takeoff_target(self, alt_amsl_m: float, pos_ned_m: tuple[float, float, float],
                       home_alt_amsl_m: float) -> tuple[float, float, float]:
        """Where a takeoff to ``alt_amsl_m`` (m AMSL, NaN: the minimum) from ``pos_ned_m``
        climbs to, with PX4's STATUSTEXTs (see :meth:`takeoff`); local NED metres around the
        world origin, whose altitude is ``home_alt_amsl_m``."""
        min_alt_m = self.params["MIS_TAKEOFF_ALT"]
        home_down = self.config.home_ned_m[2]
        min_down = home_down - min_alt_m
        if not math.isfinite(alt_amsl_m):
            target_down = min_down
            self.statustext(mavlink.MAV_SEVERITY_INFO, f"Using minimum takeoff altitude: {min_alt_m:.2f} m")
        else:
            target_down = -(alt_amsl_m - home_alt_amsl_m)
            if target_down > min_down:
                if target_down > min_down + 0.1:
                    self.statustext(mavlink.MAV_SEVERITY_CRITICAL,
                                    f"Using minimum takeoff altitude: {min_alt_m:.2f} m")
                target_down = min_down
        if target_down > pos_ned_m[2]:
            target_down = pos_ned_m[2]
            self.statustext(mavlink.MAV_SEVERITY_CRITICAL, "Already higher than takeoff altitude")
        return (pos_ned_m[0], pos_ned_m[1], target_down)

    def land(self, now_s: float) -> int:
        s = self.state
        kin = s.last_kin
        s.land_xy_ned_m = (kin.pos_ned_m[0], kin.pos_ned_m[1]) if kin else None
        s.mode = FlightMode.LAND
        if s.airborne:
            self.statustext(mavlink.MAV_SEVERITY_INFO, "Landing at current position")
        return ACCEPTED

    def return_to_launch(self, now_s: float) -> int:
        s = self.state
        s.mode, s.rtl_phase, s.rtl_target_ned_m = FlightMode.RTL, "climb", None
        if s.airborne:
            self.statustext(mavlink.MAV_SEVERITY_INFO, "Return to launch")
        return ACCEPTED

    def reposition(self, target_ned_m: tuple[float, float, float], now_s: float) -> int:
        """DO_REPOSITION: fly to a point and hold there (Hold mode)."""
        if not self.state.armed or not self.state.airborne:
            return TEMPORARILY_REJECTED
        self.state.mode = FlightMode.HOLD
        self.state.hold_ned_m = target_ned_m
        return ACCEPTED

    def on_setpoint(self, setpoint: OffboardSetpoint, now_s: float) -> None:
        self.state.setpoint, self.state.setpoint_at_s = setpoint, now_s

    def request_reboot(self) -> int:
        if self.state.armed or self.state.failed:
            return DENIED
        self.state.reboot_requested = True
        return ACCEPTED

    def _enter_hold(self) -> None:
        s = self.state
        s.mode = FlightMode.HOLD
        s.hold_ned_m = None  # set from the stopping point on the next update
        s.hold_yaw_rad = s.last_kin.yaw_rad if s.last_kin else NAN

    # ------------------------------------------------------------------ events

    def crash(self, reason: str, now_s: float) -> None:
        """A collision: motors off, on the ground, refuses to arm until rebooted."""
        s = self.state
        s.crashed, s.armed, s.airborne, s.landed_since_s = True, False, False, None
        self.statustext(mavlink.MAV_SEVERITY_EMERGENCY, f"Crash: {reason}")

    def fail(self, now_s: float) -> bool:
        """A planned vehicle failure (:mod:`.vehicle_failure`): the motors stop for good, one
        STATUSTEXT at emergency severity says so. False if it had already failed."""
        s = self.state
        if s.failed:
            return False
        s.failed, s.failed_at_s, s.setpoint = True, now_s, None
        self.statustext(FAILURE_SEVERITY, FAILURE_TEXT)
        return True

    def fence_breach(self, now_s: float, what: str) -> None:
        """GF_ACTION for a breach: 1 warn, 2 Hold, 3 RTL, 4 terminate (lands here), 5 Land.
        Called every tick the vehicle presses against the fence; acts once per mode change."""
        s = self.state
        action = int(self.params["GF_ACTION"])
        if action == 0 or not s.armed or s.failed:
            return
        target = {2: FlightMode.HOLD, 3: FlightMode.RTL, 4: FlightMode.LAND, 5: FlightMode.LAND}.get(action)
        if target is None or s.mode == target:
            if now_s - s.fence_warned_at_s >= 5.0:
                s.fence_warned_at_s = now_s
                self.statustext(mavlink.MAV_SEVERITY_WARNING, f"Geofence: {what}")
            return
        s.fence_warned_at_s = now_s
        self.statustext(mavlink.MAV_SEVERITY_CRITICAL, f"Geofence breached: {what}")
        if target == FlightMode.HOLD:
            self._enter_hold()
        elif target == FlightMode.RTL:
            self.return_to_launch(now_s)
        else:
            self.land(now_s)

    def clamp_to_fence(self, point: tuple[float, float, float]) -> tuple[float, float, float]:
        """The point moved inside the fence box."""
        lo, hi = self.config.fence_min_ned_m, self.config.fence_max_ned_m
        return tuple(min(max(p, a), b) for p, a, b in zip(point, lo, hi, strict=True))  # type: ignore[return-value]

    # ------------------------------------------------------------------ per tick

    def update(self, kin: Kinematics, now_s: float) -> Guidance:
        """Advance the state machine one tick and say what to fly (see :mod:`.flight`)."""
        return flight.update(self, kin, now_s)
