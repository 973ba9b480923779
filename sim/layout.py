"""Episode start: UAVs at their starts, obstacles and targets from the fixed layout or drawn
at random (seeded) for ``layout = "random"`` scenarios."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from sim.attrition import draw_failure_steps
from sim.cache import per_scenario
from sim.motion_codes import MOTION_CODES, TURNING_MOTIONS
from sim.scenario import ObstacleSpec, RandomLayout, Scenario, TargetSpec
from sim.state import WorldState, allocate_state

_MAX_TRIES = 2000


def _initial_velocity(motion: str, velocity: tuple[float, ...], speed: float,
                      rng: np.random.Generator) -> np.ndarray:
    """Velocity (3,) world units/step at episode start for one moving object."""
    if motion == "bounce":
        return np.asarray(velocity, float)
    if motion in TURNING_MOTIONS:
        direction = rng.standard_normal(3)
        direction[2] *= 0.3  # mostly horizontal wandering
        return direction / max(float(np.linalg.norm(direction)), 1e-9) * speed
    return np.zeros(3)


def _write_obstacle(state: WorldState, e: int, k: int, spec: ObstacleSpec, rng: np.random.Generator) -> None:
    state.obstacle_pos[e, k] = spec.position
    state.obstacle_radius[e, k] = spec.radius
    state.obstacle_motion[e, k] = MOTION_CODES[spec.motion]
    state.obstacle_speed[e, k] = spec.speed if spec.motion != "bounce" else np.linalg.norm(spec.velocity)
    state.obstacle_turn_sigma[e, k] = spec.turn_sigma_rad
    state.obstacle_vel[e, k] = _initial_velocity(spec.motion, spec.velocity, spec.speed, rng)
    if spec.motion == "patrol":
        state.obstacle_waypoints[e, k] = np.asarray(spec.waypoints, float)
    else:
        state.obstacle_waypoints[e, k] = np.asarray(spec.position, float)
    state.obstacle_to_second[e, k] = True


def _write_target(state: WorldState, e: int, k: int, spec: TargetSpec, rng: np.random.Generator,
                  uav_speed: float) -> None:
    state.target_pos[e, k] = spec.position
    state.target_motion[e, k] = MOTION_CODES[spec.motion]
    state.target_speed[e, k] = spec.speed if spec.motion != "bounce" else np.linalg.norm(spec.velocity)
    state.target_turn_sigma[e, k] = spec.turn_sigma_rad
    state.target_vel[e, k] = _initial_velocity(spec.motion, spec.velocity, spec.speed, rng)
    evasive = spec.motion == "evasive"
    state.target_sense_range[e, k] = spec.sense_range if evasive else 0.0
    state.target_flee_speed[e, k] = spec.flee_speed_frac * uav_speed if evasive else 0.0


def _draw_random_layout(scenario: Scenario, rl: RandomLayout,
                        rng: np.random.Generator) -> tuple[list[ObstacleSpec], list[TargetSpec]]:
    """Rejection-sample positions that keep ``clearance`` from UAV starts and each other."""
    size = np.asarray(scenario.space.size)
    starts = np.asarray(scenario.uav.starts)
    placed: list[tuple[np.ndarray, float]] = [(s, 0.0) for s in starts]
    obstacles: list[ObstacleSpec] = []
    targets: list[TargetSpec] = []

    def draw(radius: float) -> np.ndarray:
        lo = np.full(3, rl.margin) + radius
        hi = size - rl.margin - radius
        lo, hi = np.minimum(lo, size / 2), np.maximum(hi, size / 2)
        for _ in range(_MAX_TRIES):
            point = rng.uniform(lo, hi)
            if all(np.linalg.norm(point - p) >= r + radius + rl.clearance for p, r in placed):
                placed.append((point, radius))
                return point
        raise ValueError(f"{scenario.source}: random_layout cannot place everything with clearance "
                         f"{rl.clearance}; lower 'random_layout.clearance' or the counts")

    for k in range(rl.n_obstacles):
        radius = float(rng.uniform(*rl.obstacle_radius_range))
        point = draw(radius)
        moving = k < rl.n_moving_obstacles
        motion = rl.moving_obstacle_motion if moving else "static"
        obstacles.append(ObstacleSpec(position=tuple(point), radius=radius, motion=motion,
                                      speed=rl.moving_obstacle_speed if moving else 0.0,
                                      velocity=tuple(_initial_velocity("random_walk", (), rl.moving_obstacle_speed,
                                                                       rng)) if motion == "bounce" else (0, 0, 0)))
    for _ in range(rl.n_targets):
        point = draw(0.0)
        targets.append(TargetSpec(position=tuple(point), motion=rl.target_motion,
                                  speed=rl.target_speed, turn_sigma_rad=rl.target_turn_sigma_rad,
                                  sense_range=rl.target_sense_range, flee_speed_frac=rl.target_flee_speed_frac,
                                  velocity=tuple(_initial_velocity("random_walk", (), rl.target_speed, rng))
                                  if rl.target_motion == "bounce" else (0, 0, 0)))
    return obstacles, targets


@dataclass(frozen=True)
class _FixedLayout:
    """A fixed layout's start-of-episode arrays, (K, ...) per obstacle or target; the
    random-walk (and evasive) objects, whose start velocity is drawn, are listed in ``*_walk``."""

    obstacles: dict[str, np.ndarray]
    targets: dict[str, np.ndarray]
    obstacle_walk: tuple[tuple[int, ObstacleSpec], ...]
    target_walk: tuple[tuple[int, TargetSpec], ...]


@per_scenario
def _fixed_layout(scenario: Scenario) -> _FixedLayout:
    """The fixed layout written once into a one-world state; random-walk objects are written
    as static ones with their motion code, their start heading being drawn at each reset."""
    state = allocate_state(scenario, 1)
    unused = np.random.default_rng(0)  # nothing but a random-walk start heading draws
    for k, spec in enumerate(scenario.obstacles):
        walk = spec.motion == "random_walk"
        _write_obstacle(state, 0, k, dataclasses.replace(spec, motion="static") if walk else spec, unused)
        state.obstacle_motion[0, k] = MOTION_CODES[spec.motion]
    for k, tspec in enumerate(scenario.targets):
        walk = tspec.motion in TURNING_MOTIONS
        _write_target(state, 0, k, tspec, unused, scenario.uav.speed)
        if walk:  # the start heading is drawn at each reset
            state.target_vel[0, k] = 0.0
    obstacles = {name: getattr(state, name)[0] for name in _OBSTACLE_FIELDS}
    targets = {name: getattr(state, name)[0] for name in _TARGET_FIELDS}
    return _FixedLayout(
        obstacles, targets,
        tuple((k, o) for k, o in enumerate(scenario.obstacles) if o.motion == "random_walk"),
        tuple((k, t) for k, t in enumerate(scenario.targets) if t.motion in TURNING_MOTIONS))


_OBSTACLE_FIELDS = ("obstacle_pos", "obstacle_vel", "obstacle_radius", "obstacle_motion", "obstacle_speed",
                    "obstacle_turn_sigma", "obstacle_waypoints", "obstacle_to_second")
_TARGET_FIELDS = ("target_pos", "target_vel", "target_motion", "target_speed", "target_turn_sigma",
                  "target_sense_range", "target_flee_speed")


def reset_worlds(scenario: Scenario, state: WorldState, env_index: np.ndarray,
                 rng: np.random.Generator) -> None:
    """Start a new episode, in place, in the worlds listed in ``env_index`` (1-D int array).

    Draws, world by world in ``env_index`` order: a random layout (obstacles, then targets),
    or for a fixed layout the start headings of its random-walk obstacles, then targets; then,
    with ``[attrition]``, the failure plans of all of them (:func:`sim.attrition.draw_failure_steps`)."""
    env_index = np.asarray(env_index, dtype=np.int64)
    if env_index.size == 0:
        return
    starts = np.asarray(scenario.uav.starts, float)
    state.uav_pos[env_index] = starts
    state.uav_vel[env_index] = 0.0
    state.uav_active[env_index] = True
    state.uav_failed[env_index] = False
    state.target_found[env_index] = False
    state.visits[env_index] = 0
    state.step[env_index] = 0
    if scenario.layout == "random":
        assert scenario.random_layout is not None
        for e in env_index:
            obstacles, targets = _draw_random_layout(scenario, scenario.random_layout, rng)
            for k, spec in enumerate(obstacles):
                _write_obstacle(state, int(e), k, spec, rng)
            for k, tspec in enumerate(targets):
                _write_target(state, int(e), k, tspec, rng, scenario.uav.speed)
    else:
        _reset_fixed_layout(scenario, state, env_index, rng)
    state.uav_failure_step[env_index] = draw_failure_steps(scenario, len(env_index), rng)


def _reset_fixed_layout(scenario: Scenario, state: WorldState, env_index: np.ndarray,
                        rng: np.random.Generator) -> None:
    """The fixed layout into the worlds ``env_index``, drawing the walkers' start headings."""
    fixed = _fixed_layout(scenario)
    for name, value in (fixed.obstacles | fixed.targets).items():
        getattr(state, name)[env_index] = value
    if fixed.obstacle_walk or fixed.target_walk:
        for e in env_index:
            for k, spec in fixed.obstacle_walk:
                state.obstacle_vel[e, k] = _initial_velocity(spec.motion, spec.velocity, spec.speed, rng)
            for k, tspec in fixed.target_walk:
                state.target_vel[e, k] = _initial_velocity(tspec.motion, tspec.velocity, tspec.speed, rng)
