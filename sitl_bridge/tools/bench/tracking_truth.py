"""Truth trajectories for the tracking bench (local NED metres, seconds).

- :func:`patrol_truth`: a scenario patrol as :mod:`sim.motion` moves it: straight between two
  waypoints at constant speed, turning round instantly on arrival.
- :func:`bounce_truth`: a straight run at the obstacle's velocity.
- :func:`switching_truth`: a truth drawn from the tracker's own model: white-noise
  acceleration with a PSD that switches between the IMM's models as the Markov chain of its
  sojourn times says (one model and no switching for ``cv``).
"""

from __future__ import annotations

import numpy as np

from sim.geo import world_to_ned_m
from sim.scenario import ObstacleSpec, Scenario
from sitl_bridge.tracking import TrackerConfig, cv_process_noise, cv_transition
from sitl_bridge.tracking.models import markov_transition

#: Scans up to this long after a velocity change of the truth count as "after a turn-round".
TURN_WINDOW_S = 2.0


def patrol_truth(spec: ObstacleSpec, times_s: np.ndarray, mpu: float, step_s: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Position (T,3) and velocity (T,3) in NED of a patrol from ``position`` toward the
    second waypoint, back and forth between the two, at ``speed`` (as sim.motion does)."""
    a = world_to_ned_m(spec.waypoints[0], mpu)
    b = world_to_ned_m(spec.waypoints[1], mpu)
    start = world_to_ned_m(spec.position, mpu)
    leg_m = float(np.linalg.norm(b - a))
    speed_m_s = spec.speed * mpu / step_s
    unit = (b - a) / leg_m
    s0 = float(np.clip((start - a) @ unit, 0.0, leg_m))
    phase = (s0 + speed_m_s * times_s) % (2 * leg_m)
    outbound = phase <= leg_m
    s = np.where(outbound, phase, 2 * leg_m - phase)
    pos = a + s[:, None] * unit
    vel = np.where(outbound, 1.0, -1.0)[:, None] * unit * speed_m_s
    return pos, vel


def bounce_truth(spec: ObstacleSpec, times_s: np.ndarray, mpu: float, step_s: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """A straight run at the obstacle's velocity (a bounce between walls is a patrol's
    turn-round; the straight part is what this gives)."""
    start = world_to_ned_m(spec.position, mpu)
    vel = world_to_ned_m(spec.velocity, mpu) / step_s
    return start + times_s[:, None] * vel, np.broadcast_to(vel, (len(times_s), 3)).copy()


def moving_spec(scenario: Scenario) -> ObstacleSpec:
    """The scenario's first patrolling or bouncing obstacle (a slow bounce if it has none)."""
    for spec in scenario.obstacles:
        if spec.motion in ("patrol", "bounce"):
            return spec
    return ObstacleSpec(position=(1.0, 1.0, 1.0), radius=0.5, motion="bounce", velocity=(0.1, 0.05, 0.0))


def after_turn(times_s: np.ndarray, vel: np.ndarray, window_s: float = TURN_WINDOW_S) -> np.ndarray:
    """(T,) bool: scans within ``window_s`` after a scan whose truth velocity differs from
    the one before it (the first scan after a turn-round and those that follow it)."""
    changed = np.zeros(len(times_s), dtype=bool)
    changed[1:] = np.any(vel[1:] != vel[:-1], axis=1)
    out = np.zeros(len(times_s), dtype=bool)
    for k in np.flatnonzero(changed):
        out |= (times_s >= times_s[k]) & (times_s <= times_s[k] + window_s)
    return out


def switching_truth(config: TrackerConfig, times_s: np.ndarray, x0: np.ndarray, rng: np.random.Generator
                    ) -> tuple[np.ndarray, np.ndarray]:
    """States (T, 6) at ``times_s`` from ``x0`` (6,) at time 0, and the mode (T,) of each
    interval: white-noise acceleration of the mode's PSD; the mode starts from the chain's
    stationary distribution and switches at the start of each interval by M(dt)."""
    psd: tuple[float, ...]
    if config.model == "cv":
        psd, sojourn = (config.accel_psd_m2_s3,), None
    else:
        psd, sojourn = config.imm_accel_psd_m2_s3, config.imm_sojourn_s
    mode = 0 if sojourn is None else int(rng.choice(len(psd), p=np.asarray(sojourn) / sum(sojourn)))
    x = np.asarray(x0, dtype=float)
    states, modes = [], []
    for k, t in enumerate(times_s):
        dt = float(t - (times_s[k - 1] if k else 0.0))
        if sojourn is not None:
            mode = int(rng.choice(len(psd), p=markov_transition(dt, sojourn)[mode]))
        x = cv_transition(dt) @ x + rng.multivariate_normal(np.zeros(6), cv_process_noise(dt, psd[mode]))
        states.append(x)
        modes.append(mode)
    return np.array(states), np.array(modes)
