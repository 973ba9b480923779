"""Motion of obstacles and targets, one step at a time, batched.

Models (codes in :data:`sim.motion_codes.MOTION_CODES`):

- static: never moves.
- bounce: constant velocity; a component flips when the object would leave the space
  (spheres keep their radius inside the walls).
- patrol: straight back and forth between two waypoints at constant speed.
- random_walk: a smooth, correlated random walk: each step the velocity gets an isotropic
  Gaussian kick of ``turn_sigma * speed`` per axis (seeded) and is scaled back to ``speed``, then
  flown and bounced at the walls like ``bounce``. Steps are always ``speed`` long (inside the
  walls) and the heading persists: for small ``turn_sigma`` the turn angle per step is about
  ``turn_sigma`` times a Rayleigh(1) variable (mean ``turn_sigma * sqrt(pi / 2)``), so the
  heading decorrelates over about ``1 / turn_sigma**2`` steps. Targets' speeds may be given as
  a fraction of the UAV speed (``random_layout.target_speed_frac``).
- evasive (targets only): turns like random_walk here; :mod:`sim.evasion` then moves it (it
  flees the UAVs it senses, else wanders along that heading).
"""

from __future__ import annotations

import numpy as np

from sim.motion_codes import MOTION_CODES

_BOUNCE = MOTION_CODES["bounce"]
_PATROL = MOTION_CODES["patrol"]
_WALK = MOTION_CODES["random_walk"]
_EVADE = MOTION_CODES["evasive"]


def _reflect(pos: np.ndarray, vel: np.ndarray, radius: np.ndarray, size: np.ndarray) -> None:
    """Mirror positions (..., 3) that left [radius, size - radius] back inside, in place,
    flipping the matching velocity components."""
    lo = radius[..., None]
    hi = size - radius[..., None]
    below = pos < lo
    above = pos > hi
    pos[below] = (2 * lo - pos)[below]
    pos[above] = (2 * hi - pos)[above]
    vel[below | above] *= -1.0
    np.clip(pos, lo, np.maximum(hi, lo), out=pos)


def _turn(vel: np.ndarray, speed: np.ndarray, sigma: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Perturb directions (N, 3) by angle noise ~ sigma, keep speed (N,)."""
    noise = rng.standard_normal(vel.shape) * (sigma * speed)[:, None]
    turned = vel + noise
    norm = np.linalg.norm(turned, axis=1, keepdims=True)
    return turned / np.maximum(norm, 1e-12) * speed[:, None]


def move_objects(pos: np.ndarray, vel: np.ndarray, radius: np.ndarray, motion: np.ndarray,
                 speed: np.ndarray, turn_sigma: np.ndarray, size: np.ndarray,
                 rng: np.random.Generator, waypoints: np.ndarray | None = None,
                 to_second: np.ndarray | None = None) -> None:
    """Advance objects of shape (E, K) one step, in place.

    pos, vel (E,K,3) world units and units/step; radius, speed, turn_sigma (E,K); motion (E,K)
    int codes; size (3,). waypoints (E,K,2,3) and to_second (E,K) bool are needed for patrols.
    On return ``vel`` holds the displacement of this step, except for evasive objects, whose
    ``vel`` is only turned (:mod:`sim.evasion` moves them). Random draws (random walks and
    evasive objects): (n, 3) standard normals for the n turning objects in (e, k) order.
    """
    if not motion.any():
        return
    present = np.bincount(motion.reshape(-1), minlength=len(MOTION_CODES))
    if present[_WALK] or present[_EVADE]:
        walk = np.nonzero((motion == _WALK) | (motion == _EVADE)) if present[_EVADE] else np.nonzero(motion == _WALK)
        vel[walk] = _turn(vel[walk], speed[walk], turn_sigma[walk], rng)
    if present[_BOUNCE] or present[_WALK]:
        free = np.nonzero((motion == _BOUNCE) | (motion == _WALK))
        moved = pos[free] + vel[free]
        new_vel = vel[free]
        _reflect(moved, new_vel, radius[free], size)
        pos[free] = moved
        vel[free] = new_vel
    if present[_PATROL]:
        assert waypoints is not None and to_second is not None
        _patrol(pos.T, vel.T, speed.T, waypoints.T, to_second.T, (motion == _PATROL).T)


def _rows_or_mask(mask: np.ndarray) -> np.ndarray:
    """Selector over (K,E): the object rows k when ``mask`` covers whole rows (a fixed layout
    gives every world the same motions), else the mask itself."""
    rows = np.flatnonzero(np.logical_or.reduce(mask, axis=1))
    return rows if mask[rows].all() else mask


def _patrol(pos: np.ndarray, vel: np.ndarray, speed: np.ndarray, waypoints: np.ndarray,
            to_second: np.ndarray, mask: np.ndarray) -> None:
    """Move the patrolling objects ``mask`` (K,E) toward their current waypoint, turning round
    on arrival. Arrays are reverse-axes views: pos, vel (3,K,E), speed, to_second (K,E),
    waypoints (3,2,K,E); written in place."""
    sel = _rows_or_mask(mask)
    here = pos[:, sel]
    heading_second = to_second[sel]
    goal = np.where(heading_second, waypoints[:, 1][:, sel], waypoints[:, 0][:, sel])
    delta = goal - here
    sq = delta * delta
    dist = sq[0] + sq[1]
    dist += sq[2]
    np.sqrt(dist, out=dist)
    step = speed[sel]
    arrive = dist <= step
    direction = delta / np.maximum(dist, 1e-12)
    new = np.where(arrive, goal, here + direction * step)
    vel[:, sel] = new - here
    pos[:, sel] = new
    to_second[sel] = heading_second ^ arrive
