"""The agent's safety layer: what the policy asks for, made safe before it reaches MAVLink.

All quantities are local NED: positions in metres, velocities in m/s. Each decision holds for
``horizon_s`` (the scenario's ``step_s``). In order:

1. Speed limit: the command is clipped to ``max_speed_m_s`` in norm.
2. Obstacle reflex (the paper's eq. 14, on tracked obstacles with their predicted motion):
   if the position reached after ``horizon_s`` would come within ``avoid_distance_m`` of a
   tracked obstacle's surface (predicted to the same time; distance <= d_s), the command is
   reversed. If the reversed command ends within d_s too, the UAV escapes: it flies at the
   commanded speed (the world's step length) straight away from the predicted centre of the
   obstacle whose surface is nearest to its position now (straight up if it sits on that
   centre).

   With ``brake_accel_m_s2`` set and the vehicle's velocity given, "the position reached" is
   the path a real vehicle flies (:func:`reach_path`): its velocity moves from the measured one
   toward the command at that acceleration over the horizon, and the next decision may at worst
   have to brake to rest at the same acceleration, so the path runs on to that stop point; the
   rule looks at the path's closest approach. A kinematic world turns on the spot; a vehicle
   whose controller limits acceleration (PX4's velocity control at ``MPC_ACC_HOR``, default
   3 m/s², ``src/modules/mc_pos_control/multicopter_autonomous_params.yaml``; ArduCopter's
   ``WPNAV_ACCEL``, default 250 cm/s², ``libraries/AC_WPNav/AC_WPNav.cpp``) overshoots a
   reversal by ``v^2 / 2a`` (2.7 m at 4 m/s and 3 m/s²), more than d_s in the shipped worlds:
   without this the soak's swarm32 run flew a UAV into an obstacle after a lane-end reversal.
   Along that path a moving obstacle also grows by ``obstacle_speed_margin_m_s`` per second,
   for the turns its track has not caught up with yet.
2b. Peer reflex (the sim's step 2b, when the scenario sets ``uav.peer_reflex``): if no
   obstacle reflex fired and the position reached would come within ``peer_reflex_m`` of a
   peer's predicted position (<=), and closer to it than the UAV is now (<), the command is
   reversed.
3. Peer separation: a command that would bring the UAV within ``separation_m`` of a peer's
   predicted position loses its component toward that peer.

   With the braking model both peer rules look along :func:`reach_path` instead, against the
   peer predicted to each point's time and grown by ``peer_speed_margin_m_s`` per second
   (:func:`_peer_gap`: head-on and crossing peers, team messages up to a step old).
4. Geofence: a command that would leave the box ``[fence_min_ned, fence_max_ned]`` (shrunk
   by ``fence_margin_m``) has the offending components zeroed; with ``brake_accel_m_s2`` the
   box is tested at the stop point of :func:`reach_path`, per axis.

Rules 2 and 2b are the world's own (:func:`sim.world.step_world`, steps 2 and 2b: the policy
was trained on them), decision for decision: the same comparisons, the same escape direction
and length. ``tests/sitl_bridge/agent/test_world_parity.py`` feeds both the same geometries.
The world drops an escape component that would leave the space; here the geofence (4) does,
with its margin. Peer separation (3) and the speed limit (1) are the agent's alone, and so is
the braking model (``brake_accel_m_s2``; None, the default of :class:`SafetyConfig`, is the
world's instant velocity change, which the parity test uses).

:func:`apply_safety` is pure and returns the safe velocity and the rules that fired.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class SafetyConfig:
    """Limits in metres, seconds and m/s (local NED). fence_min/max_ned are (3,) corners."""

    max_speed_m_s: float
    avoid_distance_m: float
    separation_m: float
    fence_min_ned: tuple[float, float, float]
    fence_max_ned: tuple[float, float, float]
    fence_margin_m: float = 1.0
    horizon_s: float = 0.5
    peer_reflex_m: float | None = None
    #: the vehicle's acceleration (m/s^2) for :func:`reach_path`; None: velocity changes at once
    brake_accel_m_s2: float | None = None
    #: with the braking model: how fast (m/s) a moving obstacle may stray from its tracked
    #: velocity; it grows by this much per second along the path (:func:`path_clearance`)
    obstacle_speed_margin_m_s: float = 1.0
    #: with the braking model: how fast (m/s) a peer may stray from the velocity its last team
    #: message gave; its predicted position grows by this much per second along the path
    #: (:func:`_peer_gap`)
    peer_speed_margin_m_s: float = 2.0

    def __post_init__(self) -> None:
        if self.brake_accel_m_s2 is not None and not self.brake_accel_m_s2 > 0:
            raise ValueError(f"brake_accel_m_s2 must be > 0 m/s^2 (or None), got {self.brake_accel_m_s2!r}")
        if not self.obstacle_speed_margin_m_s >= 0:
            raise ValueError(f"obstacle_speed_margin_m_s must be >= 0 m/s, got {self.obstacle_speed_margin_m_s!r}")
        if not self.peer_speed_margin_m_s >= 0:
            raise ValueError(f"peer_speed_margin_m_s must be >= 0 m/s, got {self.peer_speed_margin_m_s!r}")


@dataclass(frozen=True)
class ObstacleEstimate:
    """A tracked obstacle: position (3,) m and velocity (3,) m/s NED at decision time, radius m."""

    pos_ned_m: np.ndarray
    vel_ned_m_s: np.ndarray
    radius_m: float


@dataclass(frozen=True)
class PeerEstimate:
    """A peer UAV: position (3,) m and velocity (3,) m/s NED at decision time."""

    pos_ned_m: np.ndarray
    vel_ned_m_s: np.ndarray


@dataclass
class SafetyResult:
    """The safe command (3,) m/s NED and the names of the rules that changed it."""

    vel_ned_m_s: np.ndarray
    fired: list[str] = field(default_factory=list)


def _surface_clearance(pos: np.ndarray, obstacles: list[ObstacleEstimate], horizon_s: float) -> np.ndarray:
    """Distance (n_obstacles,) from ``pos`` to each obstacle's surface, predicted ahead."""
    if not obstacles:
        return np.zeros(0)
    centres = np.array([o.pos_ned_m + o.vel_ned_m_s * horizon_s for o in obstacles])
    radii = np.array([o.radius_m for o in obstacles])
    return np.linalg.norm(centres - pos, axis=1) - radii


#: Samples of :func:`reach_path`: over the horizon, and over the braking that may follow it. At
#: 4 m/s and a 0.5 s horizon they lie 0.125 m apart at most, against a d_s of metres.
_PATH_SAMPLES_HORIZON = 16
_PATH_SAMPLES_BRAKING = 8


def reach_path(pos: np.ndarray, vehicle_vel: np.ndarray, cmd_vel: np.ndarray, horizon_s: float,
               accel_m_s2: float) -> tuple[np.ndarray, np.ndarray]:
    """Where a vehicle at ``pos`` (3,) m flying ``vehicle_vel`` (3,) m/s goes when commanded
    ``cmd_vel`` (3,) m/s for ``horizon_s`` and then brought to rest, its velocity changing at
    ``accel_m_s2`` at most (straight toward the command, then straight down to zero): points
    (K, 3) m local NED along that path and their times (K,) s from now, the last one the stop
    point. A bound on what an acceleration-limited controller flies, not its exact response:
    PX4's and the simulator's first-order lag reach the command no sooner."""
    change = cmd_vel - vehicle_vel
    change_norm = float(np.linalg.norm(change))
    t_turn = min(horizon_s, change_norm / accel_m_s2)
    accel = change / change_norm * accel_m_s2 if change_norm > 1e-12 else np.zeros(3)
    t = np.linspace(0.0, horizon_s, _PATH_SAMPLES_HORIZON + 1)[1:]
    t_acc = np.minimum(t, t_turn)[:, None]
    end_vel = vehicle_vel + accel * t_turn
    points = pos + vehicle_vel * t_acc + 0.5 * accel * t_acc ** 2 + end_vel * (t[:, None] - t_acc)
    speed = float(np.linalg.norm(end_vel))
    t_stop = speed / accel_m_s2
    tb = np.linspace(0.0, t_stop, _PATH_SAMPLES_BRAKING + 1)[1:]
    brake = -end_vel / speed * accel_m_s2 if speed > 1e-12 else np.zeros(3)
    tail = points[-1] + end_vel * tb[:, None] + 0.5 * brake * tb[:, None] ** 2
    return np.vstack([points, tail]), np.concatenate([t, horizon_s + tb])


#: A tracked obstacle at least this fast (m/s) counts as moving for the speed margin; the
#: tracker's estimate of a static one stays well under it.
MOVING_OBSTACLE_M_S = 0.3


def path_clearance(points: np.ndarray, times_s: np.ndarray, obstacles: list[ObstacleEstimate],
                   speed_margin_m_s: float) -> float:
    """The least distance (m) from the path ``points`` (K, 3) to any obstacle's surface, each
    obstacle predicted to each point's time ``times_s`` (K,) at its tracked velocity, a moving one
    (tracked speed >= :data:`MOVING_OBSTACLE_M_S`) grown by ``speed_margin_m_s`` per second: a
    patrolling obstacle turns, and its track's velocity lags the turn (the soak of 2026-12-18:
    a UAV caught by an obstacle that closed faster than its track said)."""
    centres = np.array([o.pos_ned_m for o in obstacles])
    velocities = np.array([o.vel_ned_m_s for o in obstacles])
    radii = np.array([o.radius_m for o in obstacles])
    moving = np.linalg.norm(velocities, axis=1) >= MOVING_OBSTACLE_M_S
    grown = radii[None] + speed_margin_m_s * times_s[:, None] * moving[None]
    predicted = centres[None] + velocities[None] * times_s[:, None, None]
    return float((np.linalg.norm(predicted - points[:, None], axis=2) - grown).min())


def _braking_path(pos: np.ndarray, vel: np.ndarray, vehicle_vel: np.ndarray | None,
                  cfg: SafetyConfig) -> tuple[np.ndarray, np.ndarray] | None:
    """:func:`reach_path` for command ``vel`` when the braking model applies (an acceleration
    configured and the vehicle's velocity known), else None: the world's rule."""
    if cfg.brake_accel_m_s2 is None or vehicle_vel is None:
        return None
    return reach_path(pos, vehicle_vel, vel, cfg.horizon_s, cfg.brake_accel_m_s2)


def reached_clearance(pos: np.ndarray, vel: np.ndarray, vehicle_vel: np.ndarray | None,
                      obstacles: list[ObstacleEstimate], cfg: SafetyConfig) -> float:
    """The clearance (m) the rule tests for command ``vel``: at the position reached after the
    horizon (the world's rule), or along :func:`reach_path` with the braking model."""
    path = _braking_path(pos, vel, vehicle_vel, cfg)
    if path is None:
        return float(_surface_clearance(pos + vel * cfg.horizon_s, obstacles, cfg.horizon_s).min())
    return path_clearance(*path, obstacles, cfg.obstacle_speed_margin_m_s)


def _obstacle_reflex(pos: np.ndarray, vel: np.ndarray, vehicle_vel: np.ndarray | None,
                     obstacles: list[ObstacleEstimate], cfg: SafetyConfig, fired: list[str]) -> np.ndarray:
    if not obstacles or not vel.any():
        return vel
    if reached_clearance(pos, vel, vehicle_vel, obstacles, cfg) > cfg.avoid_distance_m:
        return vel
    fired.append("obstacle_reflex")
    reversed_vel = -vel
    if reached_clearance(pos, reversed_vel, vehicle_vel, obstacles, cfg) > cfg.avoid_distance_m:
        return reversed_vel
    fired.append("obstacle_escape")
    return _escape(pos, vel, obstacles, cfg.horizon_s)


def _escape(pos: np.ndarray, vel: np.ndarray, obstacles: list[ObstacleEstimate], horizon_s: float) -> np.ndarray:
    """The world's escape (:func:`sim.world._escape_t`): ``vel``'s speed straight away from the
    predicted centre of the obstacle whose surface is nearest to ``pos`` now (the first of
    equals), straight up (-down) when ``pos`` is on that centre."""
    nearest = obstacles[int(np.argmin(_surface_clearance(pos, obstacles, horizon_s)))]
    away = pos - (nearest.pos_ned_m + nearest.vel_ned_m_s * horizon_s)
    norm = float(np.linalg.norm(away))
    direction = away / norm if norm > 1e-9 else np.array([0.0, 0.0, -1.0])
    return direction * float(np.linalg.norm(vel))


#: Metres of slack in :func:`_peers_within_reach` over the triangle inequality it relies on
#: (a vectorised norm may round apart from a scalar one by far less).
_REACH_SLACK_M = 1e-6


def _peers_within_reach(pos: np.ndarray, vel: np.ndarray, peers: list[PeerEstimate], reach_m: float,
                        horizon_s: float, bound: tuple[float, float] | None = None) -> list[PeerEstimate]:
    """The peers (in their order) whose predicted position lies within ``reach_m`` plus this
    step's travel ``|vel| * horizon_s`` of ``pos``: the only ones a rule that looks at the
    position reached (within ``reach_m`` of it) can act on, whatever ``vel`` of at most this
    speed it is given (the triangle inequality). One vectorised pass instead of a norm per
    peer for a team of 32 far-away peers; the rules then run unchanged on the few left. With
    the braking model, ``bound`` (:func:`_braking_bound`: how far and how long any braking path
    of a command no faster than ``vel`` runs) replaces this step's travel, and each peer's own
    travel over that time is added, from the peer's position now."""
    if len(peers) <= 1:
        return peers
    peer_pos = np.array([p.pos_ned_m for p in peers])
    peer_vel = np.array([p.vel_ned_m_s for p in peers])
    if bound is None:
        nxt = peer_pos + peer_vel * horizon_s
        reach = reach_m + float(np.linalg.norm(vel)) * horizon_s + _REACH_SLACK_M
        near = np.linalg.norm(nxt - pos, axis=1) <= reach
    else:
        extent_m, duration_s = bound
        reach_each = reach_m + extent_m + np.linalg.norm(peer_vel, axis=1) * duration_s + _REACH_SLACK_M
        near = np.linalg.norm(peer_pos - pos, axis=1) <= reach_each
    return [peer for peer, keep in zip(peers, near, strict=True) if keep]


def _peer_gap(pos: np.ndarray, vel: np.ndarray, peer: PeerEstimate, cfg: SafetyConfig,
              path: tuple[np.ndarray, np.ndarray] | None) -> tuple[float, float, float]:
    """(reach, after, now) m for the peer rules: ``reach`` is what the rules compare with their
    distances, ``after < now`` says the command closes on the peer. The world's rule (``path``
    None): the distance from the position reached after the horizon to the peer's predicted
    position then (``reach`` and ``after``), and from the position now to that same point.

    With the braking model: the closest approach along the ``path`` of :func:`reach_path` to the
    peer predicted (at its velocity) to each point's time (``after``), and the distance between
    the two now. Two UAVs closing head-on at 4 m/s each cover 8 m a second and each overshoots a
    reversal by ``v^2 / 2a`` (2.7 m at 3 m/s^2), so the world's one-step look fired too late for
    them (the partition test of 2026-12-18: two UAVs met head-on in one lane although both
    agents' peer reflex fired). For ``reach`` the peer's predicted position also grows by
    ``cfg.peer_speed_margin_m_s`` per second along the path: what the agent knows of a peer is
    its last team message (up to a decision step old, plus the bus's latency), extrapolated at
    the velocity it had then, and peers turn and accelerate in between; with 0.4 s old messages
    two UAVs crossing each other's path met in closed loop without the margin and not with it
    (the gap benchmark of 2026-12-18: two bayes-search UAVs crossing at right angles
    collided). ``after`` leaves the margin out: a peer flying beside the UAV, neither closing
    on the other, is no reason for the reflex to turn back (the separation rule, on ``reach``,
    bends a command beside a peer within about 7 m away from it instead)."""
    if path is None:
        peer_next = peer.pos_ned_m + peer.vel_ned_m_s * cfg.horizon_s
        after = float(np.linalg.norm(pos + vel * cfg.horizon_s - peer_next))
        return after, after, float(np.linalg.norm(pos - peer_next))
    points, times = path
    predicted = peer.pos_ned_m + peer.vel_ned_m_s * times[:, None]
    gaps = np.linalg.norm(points - predicted, axis=1)
    reach = float((gaps - cfg.peer_speed_margin_m_s * times).min())
    return reach, float(gaps.min()), float(np.linalg.norm(pos - peer.pos_ned_m))


def _braking_bound(vel: np.ndarray, vehicle_vel: np.ndarray | None, cfg: SafetyConfig) -> tuple[float, float] | None:
    """(extent m, duration s) bounding every :func:`reach_path` from ``vehicle_vel`` for a command
    no faster than ``vel``: no point of it is farther from the start, nor later (None: the
    world's rule). Its speed never exceeds the larger of the two speeds ``s``, and it stops
    within ``s / a`` after the horizon. The extent also holds the peers' speed margin over that
    time (:func:`_peer_gap`)."""
    if cfg.brake_accel_m_s2 is None or vehicle_vel is None:
        return None
    speed = max(float(np.linalg.norm(vel)), float(np.linalg.norm(vehicle_vel)))
    duration_s = cfg.horizon_s + speed / cfg.brake_accel_m_s2
    return (speed + cfg.peer_speed_margin_m_s) * duration_s, duration_s


def _peer_reflex(pos: np.ndarray, vel: np.ndarray, vehicle_vel: np.ndarray | None, peers: list[PeerEstimate],
                 cfg: SafetyConfig, fired: list[str]) -> np.ndarray:
    if cfg.peer_reflex_m is None or not peers or not vel.any() or "obstacle_reflex" in fired:
        return vel
    path = _braking_path(pos, vel, vehicle_vel, cfg)
    bound = _braking_bound(vel, vehicle_vel, cfg)
    for peer in _peers_within_reach(pos, vel, peers, cfg.peer_reflex_m, cfg.horizon_s, bound):
        reach, after, now = _peer_gap(pos, vel, peer, cfg, path)
        if reach <= cfg.peer_reflex_m and after < now:
            fired.append("peer_reflex")
            return -vel
    return vel


def _peer_separation(pos: np.ndarray, vel: np.ndarray, vehicle_vel: np.ndarray | None, peers: list[PeerEstimate],
                     cfg: SafetyConfig, fired: list[str]) -> np.ndarray:
    # each change below only takes a component off vel, so its speed never grows in the loop
    bound = _braking_bound(vel, vehicle_vel, cfg)
    for peer in _peers_within_reach(pos, vel, peers, cfg.separation_m, cfg.horizon_s, bound):
        peer_next = peer.pos_ned_m + peer.vel_ned_m_s * cfg.horizon_s
        path = _braking_path(pos, vel, vehicle_vel, cfg)  # for vel as the peers before left it
        if _peer_gap(pos, vel, peer, cfg, path)[0] > cfg.separation_m:
            continue
        toward = peer_next - pos
        norm = np.linalg.norm(toward)
        if norm < 1e-9:
            continue
        unit = toward / norm
        closing = float(vel @ unit)
        if closing > 0:
            vel = vel - closing * unit
            fired.append("peer_separation")
    return vel


def _geofence(pos: np.ndarray, vel: np.ndarray, vehicle_vel: np.ndarray | None, cfg: SafetyConfig,
              fired: list[str]) -> np.ndarray:
    lo = np.asarray(cfg.fence_min_ned) + cfg.fence_margin_m
    hi = np.asarray(cfg.fence_max_ned) - cfg.fence_margin_m
    path = _braking_path(pos, vel, vehicle_vel, cfg)
    nxt = pos + vel * cfg.horizon_s if path is None else path[0][-1]  # the stop point
    leaving = ((nxt < lo) & (vel < 0)) | ((nxt > hi) & (vel > 0))
    if leaving.any():
        fired.append("geofence")
        vel = np.where(leaving, 0.0, vel)
    return vel


def apply_safety(pos_ned_m: np.ndarray, vel_cmd_ned_m_s: np.ndarray, obstacles: list[ObstacleEstimate],
                 peers: list[PeerEstimate], cfg: SafetyConfig,
                 vehicle_vel_ned_m_s: np.ndarray | None = None) -> SafetyResult:
    """Make a velocity command safe (see the module docstring for the rules and order).
    ``vehicle_vel_ned_m_s`` (3,) m/s: the vehicle's measured velocity, for the braking model
    (``cfg.brake_accel_m_s2``); None or a non-finite value: the world's instant model."""
    pos = np.asarray(pos_ned_m, dtype=np.float64)
    vehicle_vel = None if vehicle_vel_ned_m_s is None else np.asarray(vehicle_vel_ned_m_s, dtype=np.float64)
    if vehicle_vel is not None and not np.isfinite(vehicle_vel).all():
        vehicle_vel = None
    vel = np.nan_to_num(np.asarray(vel_cmd_ned_m_s, dtype=np.float64), nan=0.0, posinf=0.0, neginf=0.0)
    fired: list[str] = []
    speed = float(np.linalg.norm(vel))
    if speed > cfg.max_speed_m_s:
        vel = vel * (cfg.max_speed_m_s / speed)
        fired.append("speed_limit")
    vel = _obstacle_reflex(pos, vel, vehicle_vel, obstacles, cfg, fired)
    vel = _peer_reflex(pos, vel, vehicle_vel, peers, cfg, fired)
    vel = _peer_separation(pos, vel, vehicle_vel, peers, cfg, fired)
    vel = _geofence(pos, vel, vehicle_vel, cfg, fired)
    return SafetyResult(vel_ned_m_s=vel, fired=fired)
