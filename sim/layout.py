"""Episode start: UAVs at their starts, obstacles and targets from the fixed layout or drawn
at random (seeded) for ``layout = "random"`` scenarios."""

from __future__ import annotations

import numpy as np

from sim.scenario import ObstacleSpec, RandomLayout, Scenario, TargetSpec
from sim.state import MOTION_CODES, WorldState

_MAX_TRIES = 2000


def _initial_velocity(motion: str, velocity: tuple[float, ...], speed: float,
                      rng: np.random.Generator) -> np.ndarray:
    """Velocity (3,) world units/step at episode start for one moving object."""
    if motion == "bounce":
        return np.asarray(velocity, float)
    if motion == "random_walk":
        direction = rng.standard_normal(3)
        direction[2] *= 0.3  # mostly horizontal wandering
        return direction / max(np.linalg.norm(direction), 1e-9) * speed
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


def _write_target(state: WorldState, e: int, k: int, spec: TargetSpec, rng: np.random.Generator) -> None:
    state.target_pos[e, k] = spec.position
    state.target_motion[e, k] = MOTION_CODES[spec.motion]
    state.target_speed[e, k] = spec.speed if spec.motion != "bounce" else np.linalg.norm(spec.velocity)
    state.target_turn_sigma[e, k] = spec.turn_sigma_rad
    state.target_vel[e, k] = _initial_velocity(spec.motion, spec.velocity, spec.speed, rng)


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
        obstacles.append(ObstacleSpec(position=tuple(point), radius=radius, motion=motion,  # type: ignore[arg-type]
                                      speed=rl.moving_obstacle_speed if moving else 0.0,
                                      velocity=tuple(_initial_velocity("random_walk", (), rl.moving_obstacle_speed,
                                                                       rng)) if motion == "bounce" else (0, 0, 0)))
    for _ in range(rl.n_targets):
        point = draw(0.0)
        targets.append(TargetSpec(position=tuple(point), motion=rl.target_motion,  # type: ignore[arg-type]
                                  speed=rl.target_speed,
                                  velocity=tuple(_initial_velocity("random_walk", (), rl.target_speed, rng))
                                  if rl.target_motion == "bounce" else (0, 0, 0)))
    return obstacles, targets


def reset_worlds(scenario: Scenario, state: WorldState, env_index: np.ndarray,
                 rng: np.random.Generator) -> None:
    """Start a new episode, in place, in the worlds listed in ``env_index`` (1-D int array)."""
    env_index = np.asarray(env_index, dtype=np.int64)
    if env_index.size == 0:
        return
    starts = np.asarray(scenario.uav.starts, float)
    state.uav_pos[env_index] = starts
    state.uav_vel[env_index] = 0.0
    state.uav_active[env_index] = True
    state.target_found[env_index] = False
    state.visits[env_index] = 0
    state.step[env_index] = 0
    for e in env_index:
        if scenario.layout == "random":
            assert scenario.random_layout is not None
            obstacles, targets = _draw_random_layout(scenario, scenario.random_layout, rng)
        else:
            obstacles, targets = list(scenario.obstacles), list(scenario.targets)
        for k, spec in enumerate(obstacles):
            _write_obstacle(state, int(e), k, spec, rng)
        for k, tspec in enumerate(targets):
            _write_target(state, int(e), k, tspec, rng)
