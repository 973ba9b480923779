"""The agent's guarded take-off: the climb from the pad to the UAV's start altitude, checked against
the tracked obstacles and the heard peers at every decision step.

Why: the autopilot's own take-off climbs straight up and knows nothing of the swarm's obstacles.
PX4's Takeoff mode ascends vertically at ``MPC_TKO_SPEED`` (``Takeoff climb rate``, default
1.5 m/s, ``src/modules/mc_pos_control/multicopter_takeoff_land_params.yaml``; the simulator's
``sitl_bridge/autopilot/flight_logic.py: _takeoff``); ArduCopter's GUIDED user take-off climbs in
its ``TakeOff`` sub-mode (``ArduCopter/mode_guided.cpp: ModeGuided::takeoff_run``). A 30 m start
altitude at 1.5 m/s is 20 s of climb, long enough for a moving obstacle to cross the column:
before this guard the agent handed the take-off to the autopilot and started its tracker and
safety layer only once up, and in the gap benchmark of 2026-12-18 one vehicle climbed into a
moving obstacle that had drifted to 7 m from its column (``README.md``, mission 17).

Phases (one :meth:`TakeoffGuard.step` per decision step; the runner does what it answers):

``pad``
    On the ground (a vehicle on the pad is out of play: the simulator's collisions count
    airborne vehicles only, :mod:`sitl_bridge.sitl.fleet`). First it holds ``settle_s``, the
    time the tracker needs to confirm what the radar sees from the pad (the shipped tracker
    confirms a track after 3 hits in 4 scans, the server scans once a step: the runner passes
    4 steps); without it the first step judged the column with no tracks at all (seen in the
    take-off test: a climb started at once beside an obstacle 3 m away). Then the climb is tested:
    the vertical path at ``climb_m_s`` over the next ``pad_lookahead_s`` against every tracked
    obstacle predicted to each point's time and grown by the safety layer's speed margin
    (:func:`sitl_bridge.agent.safety.path_clearance`), and the safety layer's rules on the first
    step of it (peers, obstacles). Clear: :data:`TAKE_OFF` (arm, the autopilot's take-off).
    Not clear: :data:`HOLD` on the pad, until it is, or for ``hold_max_s`` at most (then the
    take-off starts anyway, guarded as below, and the runner says so).
``climb``
    The autopilot climbs. Each step the safety layer judges the climb as a command (straight
    up at the faster of ``climb_m_s`` and the measured climb rate, with the braking model from
    the measured velocity); when an avoidance rule changes it (:data:`AVOIDANCE_RULES`) the
    agent takes over: :data:`HAND_OVER`, OFFBOARD (GUIDED) with the safe velocity; PX4 leaves
    Takeoff for Offboard on the mode command once setpoints stream, and ArduCopter's GUIDED
    take-off ends when a velocity target arrives (``ModeGuided::set_velocity`` ->
    ``set_velaccel``: a sub-mode other than ``VelAccel``, TakeOff included, starts velocity
    control, ``ArduCopter/mode_guided.cpp``); the simulated autopilots do the same
    (``sitl_bridge/autopilot/arducopter.py``: "the takeoff ends when a client takes over").
``guided``
    In OFFBOARD: :data:`GUIDE`, the safe velocity of a climb command every step (the
    reflex reverses it; an escape leaves straight away from the obstacle at the vehicle's full
    speed, as the world's escape runs at the UAV's full step; the geofence keeps it off the
    ground).

Both end in :data:`DONE` once the vehicle is up (:func:`sitl_bridge.links.base.takeoff_done`).
All positions local NED metres (the frame of the decision path), velocities m/s, times swarm
seconds. Pure: no link, no clock; :class:`sitl_bridge.agent.runner.AgentRunner` acts on it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sitl_bridge.agent.safety import (
    ObstacleEstimate,
    PeerEstimate,
    SafetyConfig,
    apply_safety,
    path_clearance,
    reached_clearance,
)

#: What the guard tells the runner to do this step.
HOLD, TAKE_OFF, CLIMB, HAND_OVER, GUIDE, DONE = "hold", "take_off", "climb", "hand_over", "guide", "done"
#: Safety rules whose firing on the climb means the climb is not safe as it is.
AVOIDANCE_RULES = frozenset({"obstacle_reflex", "obstacle_escape", "peer_reflex", "peer_separation"})
#: PX4's MPC_TKO_SPEED default (m/s), the climb the guard assumes and commands once guided.
DEFAULT_CLIMB_M_S = 1.5
#: Samples of the pad test's vertical path.
_PAD_SAMPLES = 16


@dataclass(frozen=True)
class TakeoffStep:
    """One step's answer: ``action`` (:data:`HOLD` ... :data:`DONE`), the velocity (3,) m/s NED to
    command for :data:`HAND_OVER` and :data:`GUIDE` (zeros otherwise), the safety rules that
    fired on the climb, the least clearance (m) of the tested path to a tracked obstacle's
    surface (inf with no track), and on the pad why: ``settling``, ``blocked``, ``clear``,
    ``hold limit``."""

    action: str
    vel_ned_m_s: np.ndarray
    fired: tuple[str, ...] = ()
    clearance_m: float = float("inf")
    reason: str = ""


@dataclass
class TakeoffGuard:
    """The phases of the module docstring for one take-off to ``altitude_m`` metres above home.

    ``safety``: the agent's limits (d_s, braking model, geofence); ``climb_m_s`` > 0;
    ``settle_s``: the least time on the pad; ``pad_lookahead_s``: how far ahead the pad test
    looks; ``hold_max_s``: the longest hold on the pad (swarm seconds, >= ``settle_s``).
    ``held_s`` and ``guided`` say afterwards what it did."""

    safety: SafetyConfig
    altitude_m: float
    climb_m_s: float = DEFAULT_CLIMB_M_S
    settle_s: float = 0.0
    pad_lookahead_s: float = 4.0
    hold_max_s: float = 60.0
    phase: str = "pad"
    held_s: float = 0.0
    guided: bool = False
    _hold_since_s: float | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        for name in ("altitude_m", "climb_m_s", "pad_lookahead_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")
        if not self.settle_s >= 0:
            raise ValueError(f"settle_s must be >= 0 s, got {self.settle_s!r}")
        if not self.hold_max_s >= self.settle_s:
            raise ValueError(f"hold_max_s must be >= settle_s ({self.settle_s} s), got {self.hold_max_s!r}")

    @property
    def climb_ned_m_s(self) -> np.ndarray:
        """The climb command (3,) m/s NED: straight up at ``climb_m_s``."""
        return np.array([0.0, 0.0, -self.climb_m_s])

    def step(self, now_s: float, pos_ned_m: np.ndarray, vel_ned_m_s: np.ndarray, up: bool,
             obstacles: list[ObstacleEstimate], peers: list[PeerEstimate]) -> TakeoffStep:
        """This step's answer for the vehicle at ``pos_ned_m`` (3,) m flying ``vel_ned_m_s`` (3,)
        m/s (NaN: unknown), ``up`` whether it has reached the altitude (``takeoff_done``)."""
        pos = np.asarray(pos_ned_m, float)
        vel = np.asarray(vel_ned_m_s, float)
        vehicle_vel = vel if np.isfinite(vel).all() else np.zeros(3)
        if self.phase == "pad":
            return self._pad(now_s, pos, vehicle_vel, obstacles, peers)
        if up:
            self.phase = "up"
            return TakeoffStep(DONE, np.zeros(3))
        climb = self.climb_ned_m_s
        if self.phase == "climb":  # the autopilot's climb as it is flown
            climb = np.array([0.0, 0.0, min(-self.climb_m_s, float(vehicle_vel[2]))])
        result = apply_safety(pos, climb, obstacles, peers, self.safety, vehicle_vel)
        fired = tuple(result.fired)
        clearance = _clearance(pos, climb, vehicle_vel, obstacles, self.safety)
        vel = _full_speed_escape(result.vel_ned_m_s, fired, self.safety.max_speed_m_s)
        if self.phase == "guided":
            return TakeoffStep(GUIDE, vel, fired, clearance)
        if AVOIDANCE_RULES.intersection(fired):
            self.phase, self.guided = "guided", True
            return TakeoffStep(HAND_OVER, vel, fired, clearance)
        return TakeoffStep(CLIMB, np.zeros(3), fired, clearance)

    def _pad(self, now_s: float, pos: np.ndarray, vehicle_vel: np.ndarray, obstacles: list[ObstacleEstimate],
             peers: list[PeerEstimate]) -> TakeoffStep:
        climb = self.climb_ned_m_s
        lookahead_s = min(self.pad_lookahead_s, self.altitude_m / self.climb_m_s)
        times = np.linspace(0.0, lookahead_s, _PAD_SAMPLES + 1)
        column = pos + climb * times[:, None]
        clearance = (path_clearance(column, times, obstacles, self.safety.obstacle_speed_margin_m_s)
                     if obstacles else float("inf"))
        fired = tuple(apply_safety(pos, climb, obstacles, peers, self.safety, vehicle_vel).fired)
        blocked = clearance <= self.safety.avoid_distance_m or bool(AVOIDANCE_RULES.intersection(fired))
        if self._hold_since_s is None:
            self._hold_since_s = now_s
        self.held_s = max(now_s - self._hold_since_s, 0.0)
        if self.held_s < self.settle_s:
            return TakeoffStep(HOLD, np.zeros(3), fired, clearance, "settling")
        if blocked and self.held_s < self.hold_max_s:
            return TakeoffStep(HOLD, np.zeros(3), fired, clearance, "blocked")
        self.phase = "climb"
        return TakeoffStep(TAKE_OFF, np.zeros(3), fired, clearance, "hold limit" if blocked else "clear")


def _full_speed_escape(vel: np.ndarray, fired: tuple[str, ...], max_speed_m_s: float) -> np.ndarray:
    """An escape (``obstacle_escape``) at the vehicle's full speed instead of the gentle climb
    rate it was derived from: the world's escape runs at the commanded speed, which there is
    always the UAV's full step (:func:`sim.world.step_world`, step 2)."""
    speed = float(np.linalg.norm(vel))
    if "obstacle_escape" not in fired or speed < 1e-9:
        return vel
    return vel * (max_speed_m_s / speed)


def _clearance(pos: np.ndarray, cmd: np.ndarray, vehicle_vel: np.ndarray, obstacles: list[ObstacleEstimate],
               cfg: SafetyConfig) -> float:
    """The clearance (m) the obstacle reflex tests for ``cmd``, inf with no track (for the log)."""
    return reached_clearance(pos, cmd, vehicle_vel, obstacles, cfg) if obstacles else float("inf")
