"""AUTO.MISSION: flying the uploaded mission item by item (scalar Python, no I/O).

The stored items become :class:`MissionStep` s with targets in local NED metres (world
frame) when the list is uploaded; :func:`update` flies the current one each tick and reports
progress as PX4's navigator and mission manager do (``src/modules/navigator/mission.cpp``,
``src/modules/mavlink/mavlink_mission.cpp``, ``MavlinkMissionManager::send``): MISSION_CURRENT
whenever the current item changes (and once a second, from the handler), MISSION_ITEM_REACHED
when an item is reached.

- NAV_TAKEOFF: climb at MPC_TKO_SPEED above the current point to the item's altitude, at least
  home + MIS_TAKEOFF_ALT (as :meth:`~sitl_bridge.autopilot.autopilot.Autopilot.takeoff_target`);
  reached within :data:`ALT_ACCEPTANCE_M`.
- NAV_WAYPOINT, NAV_LOITER_TIME, NAV_LOITER_UNLIM: fly to the point; reached within the
  acceptance radius (WAYPOINT param2, else :data:`DEFAULT_ACCEPTANCE_M`) horizontally and
  :data:`ALT_ACCEPTANCE_M` vertically, then wait param1 seconds (hold time / loiter time;
  LOITER_UNLIM never goes on). A vehicle on the ground climbs first (PX4 inserts a takeoff
  before a mission that starts on the ground).
- NAV_LAND: fly to the point at the current altitude (lat = lon = 0: land where it is), then
  land; reached when landed (COM_DISARM_LAND then disarms).
- NAV_RETURN_TO_LAUNCH: reached at once, then the vehicle is in RTL mode.
- Items without a position (DO_*, CONDITION_*): reached at once, nothing flown.
- After the last item the vehicle holds where it is, still in Mission mode ("Mission
  finished"); MISSION_CURRENT then reports MISSION_STATE_COMPLETE.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import common as mavlink

from sitl_bridge.autopilot import flight_logic as flight
from sitl_bridge.autopilot.kinematics import Guidance, Kinematics
from sitl_bridge.autopilot.mission_items import GLOBAL_FRAMES, RELATIVE_ALT_FRAMES, MissionItem
from sitl_bridge.autopilot.modes import FlightMode

if TYPE_CHECKING:
    from sitl_bridge.autopilot.autopilot import Autopilot

NAN = math.nan
#: Horizontal acceptance radius when a waypoint gives none, m (ours; PX4 reads NAV_ACC_RAD).
DEFAULT_ACCEPTANCE_M = 2.0
#: Vertical acceptance, m (ours; PX4 reads NAV_MC_ALT_RAD).
ALT_ACCEPTANCE_M = 0.8

TAKEOFF, WAYPOINT, LAND = mavlink.MAV_CMD_NAV_TAKEOFF, mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_CMD_NAV_LAND
RTL = mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH
LOITER_UNLIM, LOITER_TIME = mavlink.MAV_CMD_NAV_LOITER_UNLIM, mavlink.MAV_CMD_NAV_LOITER_TIME
POSITION_COMMANDS = frozenset({TAKEOFF, WAYPOINT, LAND, LOITER_UNLIM, LOITER_TIME})

#: (lat_deg, lon_deg, alt_m, alt_is_relative_to_home) -> (north, east, down) m, world NED.
ToNed = Callable[[float, float, float, bool], tuple[float, float, float]]


@dataclass(frozen=True)
class MissionStep:
    """One item to fly: its seq and command, the target (m, world NED; NaN without a
    position), the horizontal acceptance (m) and the time to wait there (s; inf: forever)."""

    seq: int
    command: int
    target_ned_m: tuple[float, float, float]
    acceptance_m: float
    hold_s: float
    land_here: bool = False


@dataclass
class MissionRun:
    """Progress through the steps: the current index, the last reached seq (-1: none),
    when the current point was reached (s) and whether the mission is finished."""

    steps: tuple[MissionStep, ...]
    current: int = 0
    reached: int = -1
    arrived_at_s: float | None = None
    finished: bool = False
    started: bool = False

    @property
    def total(self) -> int:
        return len(self.steps)

    def restart_at(self, seq: int) -> None:
        self.current, self.arrived_at_s, self.finished = seq, None, False


def steps_from_items(items: Sequence[MissionItem], to_ned: ToNed) -> tuple[MissionStep, ...]:
    """The flown form of stored mission ``items`` (module docstring)."""
    steps = []
    for item in items:
        target = (NAN, NAN, NAN)
        if item.frame in GLOBAL_FRAMES and item.command in POSITION_COMMANDS:
            target = to_ned(item.lat_deg, item.lon_deg, item.z, item.frame in RELATIVE_ALT_FRAMES)
        p1, p2 = item.params[0], item.params[1]
        acceptance = p2 if item.command == WAYPOINT and math.isfinite(p2) and p2 > 0 else DEFAULT_ACCEPTANCE_M
        hold = p1 if item.command in (WAYPOINT, LOITER_TIME) and math.isfinite(p1) and p1 > 0 else 0.0
        if item.command == LOITER_UNLIM:
            hold = math.inf
        steps.append(MissionStep(item.seq, item.command, target, acceptance, hold,
                                 land_here=item.command == LAND and item.x == 0 and item.y == 0))
    return tuple(steps)


def mission_state(ap: Autopilot) -> int:
    """MISSION_STATE of vehicle ``ap`` for MISSION_CURRENT."""
    run = ap.mission_run
    if run is None or not run.steps:
        return mavlink.MISSION_STATE_NO_MISSION
    if run.finished:
        return mavlink.MISSION_STATE_COMPLETE
    if not run.started:
        return mavlink.MISSION_STATE_NOT_STARTED
    return mavlink.MISSION_STATE_ACTIVE if ap.state.mode == FlightMode.MISSION else mavlink.MISSION_STATE_PAUSED


def current_message(ap: Autopilot) -> mavlink.MAVLink_message:
    """MISSION_CURRENT now (total UINT16_MAX without a mission, as PX4's ``send_mission_current``)."""
    run = ap.mission_run
    total = run.total if run is not None and run.steps else 65535
    seq = run.steps[min(run.current, run.total - 1)].seq if run is not None and run.steps else 0
    return mavlink.MAVLink_mission_current_message(seq, total, mission_state(ap), 0)


def _advance(ap: Autopilot, run: MissionRun, now_s: float) -> None:
    step = run.steps[run.current]
    run.reached = step.seq
    ap.outbox.append(mavlink.MAVLink_mission_item_reached_message(step.seq))
    run.arrived_at_s = None
    if run.current + 1 >= run.total:
        run.finished = True
        ap.statustext(mavlink.MAV_SEVERITY_INFO, "Mission finished, loitering")
        ap.state.hold_ned_m = None
    else:
        run.current += 1
    ap.outbox.append(current_message(ap))


def update(ap: Autopilot, kin: Kinematics, now_s: float) -> Guidance:
    """One tick of Mission mode: the guidance of the current step (module docstring)."""
    run = ap.mission_run
    if run is None or not run.steps or run.finished:
        return flight.hold(ap, kin)
    if not run.started:
        run.started = True
        ap.outbox.append(current_message(ap))
    step = run.steps[run.current]
    if step.command == RTL:
        _advance(ap, run, now_s)
        ap.return_to_launch(now_s)
        return flight.rtl(ap, kin)
    if step.command not in POSITION_COMMANDS:
        _advance(ap, run, now_s)
        return flight.hold(ap, kin)
    if step.command == TAKEOFF:
        return _fly_takeoff(ap, run, step, kin, now_s)
    if step.command == LAND:
        return _fly_land(ap, run, step, kin, now_s)
    return _fly_waypoint(ap, run, step, kin, now_s)


def complete_touchdown(ap: Autopilot, now_s: float) -> None:
    """The NAV_LAND item is reached at touchdown even when the vehicle disarmed in that same
    tick (ArduCopter disarms as its landing detector fires, ``Copter::update_land_detector``,
    and ``ModeAuto::verify_land`` completes the item on ``land_complete``); a no-op otherwise."""
    run = ap.mission_run
    if ap.state.mode != FlightMode.MISSION or run is None or not run.steps or run.finished:
        return
    if run.steps[run.current].command == LAND and run.arrived_at_s is not None and not ap.in_air:
        _advance(ap, run, now_s)


def _min_takeoff_down(ap: Autopilot) -> float:
    return ap.config.home_ned_m[2] - ap.params["MIS_TAKEOFF_ALT"]


def _climb(ap: Autopilot, kin: Kinematics, down_m: float) -> Guidance:
    ap.state.hold_ned_m = None
    return flight.guidance(ap, (kin.pos_ned_m[0], kin.pos_ned_m[1], down_m), (NAN, NAN, NAN), kin.yaw_rad,
                           cap_up=ap.params["MPC_TKO_SPEED"])


def _fly_takeoff(ap: Autopilot, run: MissionRun, step: MissionStep, kin: Kinematics, now_s: float) -> Guidance:
    down = step.target_ned_m[2]
    down = _min_takeoff_down(ap) if not math.isfinite(down) else min(down, _min_takeoff_down(ap))
    down = min(down, kin.pos_ned_m[2])
    if ap.in_air and abs(kin.pos_ned_m[2] - down) < ALT_ACCEPTANCE_M:
        _advance(ap, run, now_s)
        return flight.hold(ap, kin)
    return _climb(ap, kin, down)


def _fly_waypoint(ap: Autopilot, run: MissionRun, step: MissionStep, kin: Kinematics, now_s: float) -> Guidance:
    n, e, d = step.target_ned_m
    if not ap.in_air:  # a mission that starts on the ground climbs first
        return _climb(ap, kin, min(d, _min_takeoff_down(ap)))
    target = ap.clamp_to_fence((n, e, d))
    horizontal = math.hypot(kin.pos_ned_m[0] - target[0], kin.pos_ned_m[1] - target[1])
    vertical = abs(kin.pos_ned_m[2] - target[2])
    if run.arrived_at_s is None and horizontal <= step.acceptance_m and vertical <= ALT_ACCEPTANCE_M:
        run.arrived_at_s = now_s
    if run.arrived_at_s is not None and now_s - run.arrived_at_s >= step.hold_s:
        _advance(ap, run, now_s)
    return flight.guidance(ap, target, (NAN, NAN, NAN), ap.state.hold_yaw_rad)


def _fly_land(ap: Autopilot, run: MissionRun, step: MissionStep, kin: Kinematics, now_s: float) -> Guidance:
    if not ap.in_air:
        if run.arrived_at_s is not None:  # touched down
            _advance(ap, run, now_s)
        return flight.hold(ap, kin)
    n, e = (kin.pos_ned_m[0], kin.pos_ned_m[1]) if step.land_here else step.target_ned_m[:2]
    if run.arrived_at_s is None:
        if math.hypot(kin.pos_ned_m[0] - n, kin.pos_ned_m[1] - e) > step.acceptance_m:
            return flight.guidance(ap, (n, e, kin.pos_ned_m[2]), (NAN, NAN, NAN), ap.state.hold_yaw_rad)
        run.arrived_at_s = now_s
        ap.statustext(mavlink.MAV_SEVERITY_INFO, "Landing at mission position")
    return flight.land(ap, kin, (n, e))
