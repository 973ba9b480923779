"""Evasive targets (the paper's "hostile drones", issue 12): a target that senses a UAV flies
away from it; otherwise it wanders.

A target with motion ``evasive`` senses the flying UAVs within its own ``target_sense_range``
(world units). When it senses any, its displacement this step is ``flee_speed`` (world units
per step, at most the UAV speed) along the sum over those UAVs of ``(target - uav) / d^2``
(d their distance): away from the nearest UAV(s), each UAV weighted by 1/d so the closest
dominates; UAVs on opposite sides cancel, so a cornered or pincered target slows down (a UAV
exactly on the target adds nothing; a zero sum leaves it still). Otherwise it wanders: its
heading turned as a ``random_walk`` target's (:mod:`sim.motion`, the same seeded normals) at its
wander ``speed``. Either move then goes through the UAVs' obstacle reflex of eq. 14
(:func:`sim.reflex.obstacle_reflex_t`: reversed near an obstacle, escaping when the reversal is
no safer) and a component that would leave the space [0, size) is dropped, so the target stays
inside. Its velocity is the displacement it flew.

Targets sense the UAVs where they are at the start of the step (before they fly it) and avoid
the obstacles where those are after this step's motion, as the UAVs do. Found targets keep
evading. Every float is computed in the order the compiled twin (:mod:`sim.compiled.step_kernel`,
``_evade``) uses.
"""

from __future__ import annotations

import numpy as np

from sim.reflex import obstacle_reflex_t


def evade_t(target_pos: np.ndarray, target_vel: np.ndarray, evasive: np.ndarray, sense_range: np.ndarray,
            flee_speed: np.ndarray, uav_pos: np.ndarray, uav_active: np.ndarray, obstacles: np.ndarray,
            radius: np.ndarray, avoid_distance: float, size_t: np.ndarray) -> None:
    """Move the ``evasive`` (T,E) targets one step, in place (see the module docstring).

    World-last arrays: target_pos, target_vel (3,T,E), world units and units/step, target_vel
    already turned for this step; sense_range, flee_speed (T,E); uav_pos (3,U,E), uav_active
    (U,E) bool; obstacles (3,O,E), radius (O,E); avoid_distance d_s; size_t (3,1,1)."""
    old = target_pos.copy()
    diff = old[:, :, None, :] - uav_pos[:, None, :, :]  # (3,T,U,E): away from each UAV
    sq = diff * diff
    dist_sq = sq[0] + sq[1]
    dist_sq += sq[2]
    sensed = dist_sq <= (sense_range * sense_range)[:, None, :]
    sensed &= uav_active[None]
    sensed &= evasive[:, None, :]
    pushing = sensed & (dist_sq > 0.0)
    push = np.divide(diff, dist_sq, out=np.zeros_like(diff), where=pushing[None])
    away = np.zeros(old.shape)
    for u in range(uav_pos.shape[1]):  # in UAV order, as the kernel sums
        away += push[:, :, u]
    fleeing = np.logical_or.reduce(sensed, axis=1)
    sq_away = away * away
    norm = sq_away[0] + sq_away[1]
    norm += sq_away[2]
    np.sqrt(norm, out=norm)
    moves = norm > 1e-12
    flee = np.where(moves, away / np.where(moves, norm, 1.0) * flee_speed, 0.0)
    disp = np.where(fleeing, flee, target_vel)
    disp *= evasive
    if obstacles.shape[1]:
        obstacle_reflex_t(old, disp, obstacles, radius, avoid_distance, size_t)
    reached = old + disp
    disp[(reached < 0.0) | (reached >= size_t)] = 0.0
    np.copyto(target_pos, old + disp, where=evasive[None])
    np.copyto(target_vel, disp, where=evasive[None])
