"""The obstacle reflex of eq. 14 and the geometry it needs, on world-last arrays, for whatever
flies: the UAVs (:func:`sim.world.step_world`, step 2) and the evasive targets
(:mod:`sim.evasion`) avoid obstacles with these same functions.

Arrays are "world-last": the reverse-axes view ``a.T`` of a state array, e.g. (3, U, E) for
``uav_pos``, contiguous for states from :func:`sim.state.allocate_state`, so every loop runs
over the worlds innermost. Any layout gives the same numbers. Distances are world units.
"""

from __future__ import annotations

import numpy as np


def pair_sq_distances_t(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Squared distances (A, B, E) between points a (3, A, E) and b (3, B, E), world-last,
    summed x, y, z in that order."""
    diff = a[:, :, None, :] - b[:, None, :, :]
    diff *= diff
    total = diff[0] + diff[1]
    total += diff[2]
    return total


def surface_distances_t(points: np.ndarray, obstacles: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """Distance (A, O, E) from points (3, A, E) to obstacle surfaces (3, O, E) / (O, E),
    world-last; <= 0 inside."""
    surface = np.sqrt(pair_sq_distances_t(points, obstacles))
    surface -= radius[None]
    return surface


def escape_t(old: np.ndarray, disp: np.ndarray, obstacles: np.ndarray, radius: np.ndarray,
             cornered: np.ndarray, size_t: np.ndarray) -> None:
    """The reflex's escape, in place on ``disp`` (3,A,E) for the ``cornered`` (A,E) movers: their
    step length straight away from the centre of the obstacle (3,O,E), radius (O,E), whose
    surface is nearest to ``old`` (3,A,E); straight up when a mover sits on that centre. A
    component that would take it out of the space (``size_t`` (3,1,1)) is dropped."""
    nearest = np.argmin(surface_distances_t(old, obstacles, radius), axis=1)  # (A,E), the first on ties
    centre = np.take_along_axis(obstacles, np.broadcast_to(nearest[None], old.shape), axis=1)
    away = old - centre
    norm = np.sqrt((away[0] * away[0] + away[1] * away[1]) + away[2] * away[2])
    step = np.sqrt((disp[0] * disp[0] + disp[1] * disp[1]) + disp[2] * disp[2])
    on_centre = norm <= 1e-9
    escape = away / np.where(on_centre, 1.0, norm) * step
    escape[:, on_centre] = 0.0
    escape[2][on_centre] = step[on_centre]
    reached = old + escape
    escape[(reached < 0.0) | (reached >= size_t)] = 0.0
    np.copyto(disp, escape, where=cornered[None])


def obstacle_reflex_t(old: np.ndarray, disp: np.ndarray, obstacles: np.ndarray, radius: np.ndarray,
                      avoid_distance: float, size_t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 14 for movers at ``old`` (3,A,E) about to fly ``disp`` (3,A,E), in place on ``disp``.

    A moving mover whose proposed position comes within ``avoid_distance`` (d_s) of an obstacle
    surface flies the reversed move instead (kappa1 = 1); if the reversed position is within
    d_s too, it escapes (:func:`escape_t`). Returns
    (proposed positions (3,A,E) after the reflex, reflex (A,E) bool)."""
    proposed = old + disp
    reflex = np.logical_or.reduce(surface_distances_t(proposed, obstacles, radius) <= avoid_distance, axis=1)
    reflex &= np.logical_or.reduce(disp != 0.0, axis=0)
    if reflex.any():
        np.negative(disp, out=disp, where=reflex)
        proposed = old + disp
        cornered = np.logical_or.reduce(surface_distances_t(proposed, obstacles, radius) <= avoid_distance, axis=1)
        cornered &= reflex
        if cornered.any():
            escape_t(old, disp, obstacles, radius, cornered, size_t)
            proposed = old + disp
    return proposed, reflex
