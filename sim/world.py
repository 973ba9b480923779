"""One step of the batched world: obstacles and targets move, UAVs fly their displacement
through the paper's reflex (eq. 14) and border rule (eq. 16), collisions crash UAVs, the
team's visit grid counts cells (eq. 11) and the radar finds targets (eq. 10).

Pure numpy: no I/O, no clock. Randomness comes from the Generator passed in.

Order within a step (documented because reward terms depend on it):

1. Obstacles and targets move (:func:`sim.motion.move_objects`).
2. Each active UAV proposes ``pos + displacement``. If the proposed position comes within
   ``avoid_distance`` (d_s) of an obstacle's surface, kappa1 = 1 and the action is reversed
   (eq. 14): the UAV flies ``pos - displacement`` instead.
3. If the resulting position leaves the space, the UAV is reset to its previous position
   (eq. 16) and the step counts as a border crossing.
4. A UAV inside an obstacle (distance to surface <= 0, kappa2 = 1 of eq. 15) or within
   ``separation`` of another UAV has collided: it crashes and stays inactive until reset.
5. ``n_p`` is the team visit count of the cell the UAV is now in, read before this step's
   visits are added.
6. Targets within ``radar_range`` are detected with ``target_detection_prob``; a target not
   found before is newly found by every UAV that detects it this step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.motion import move_objects
from sim.scenario import Scenario
from sim.state import WorldState


@dataclass
class StepEvents:
    """What happened in one step, per UAV (E,U) unless noted.

    moved: the UAV changed position; reflex: kappa1 (the action was reversed);
    collided: kappa2 (crashed into an obstacle or another UAV this step); border: reset by eq. 16;
    visit_count: n_p before this step; newly_found (E,U,T): targets this UAV found first;
    new_targets (E,U) int: their number; all_found_now (E,): the team completed the search
    this step; displacement (E,U,3): what was flown.
    """

    moved: np.ndarray
    reflex: np.ndarray
    collided: np.ndarray
    border: np.ndarray
    visit_count: np.ndarray
    newly_found: np.ndarray
    new_targets: np.ndarray
    all_found_now: np.ndarray
    displacement: np.ndarray


def cell_index(pos: np.ndarray, cell_size: float, grid_shape: tuple[int, int, int]) -> np.ndarray:
    """Integer visit-grid cell (..., 3) of world positions (..., 3), clipped into the grid."""
    idx = np.floor(pos / cell_size).astype(np.int64)
    return np.clip(idx, 0, np.asarray(grid_shape) - 1)


def obstacle_surface_distance(pos: np.ndarray, obstacle_pos: np.ndarray,
                              obstacle_radius: np.ndarray) -> np.ndarray:
    """Distance from UAVs (E,U,3) to obstacle surfaces (E,O,3)/(E,O): (E,U,O), <= 0 inside."""
    diff = pos[:, :, None, :] - obstacle_pos[:, None, :, :]
    return np.sqrt(np.einsum("euok,euok->euo", diff, diff)) - obstacle_radius[:, None, :]


def _uav_separation_hits(pos: np.ndarray, active: np.ndarray, separation: float) -> np.ndarray:
    """(E,U) bool: an active UAV within ``separation`` of another active UAV."""
    U = pos.shape[1]
    if U < 2 or separation <= 0:
        return np.zeros(active.shape, bool)
    diff = pos[:, :, None, :] - pos[:, None, :, :]
    dist2 = np.einsum("euvk,euvk->euv", diff, diff)
    close = (dist2 <= separation * separation) & active[:, :, None] & active[:, None, :]
    close[:, np.arange(U), np.arange(U)] = False
    return close.any(axis=2)


def step_world(scenario: Scenario, state: WorldState, displacement: np.ndarray,
               rng: np.random.Generator, reflex_enabled: bool = True) -> StepEvents:
    """Advance all worlds one step in place. ``displacement`` is (E,U,3) world units per step
    (already limited to the speed by the action set). Returns the step's events."""
    size = np.asarray(scenario.space.size)
    move_objects(state.obstacle_pos, state.obstacle_vel, state.obstacle_radius, state.obstacle_motion,
                 state.obstacle_speed, state.obstacle_turn_sigma, size, rng,
                 state.obstacle_waypoints, state.obstacle_to_second)
    if state.target_motion.any():
        move_objects(state.target_pos, state.target_vel, np.zeros(state.target_speed.shape),
                     state.target_motion, state.target_speed, state.target_turn_sigma, size, rng)

    active = state.uav_active
    disp = np.where(active[..., None], displacement, 0.0)
    old = state.uav_pos
    proposed = old + disp
    if reflex_enabled and state.obstacle_pos.shape[1]:
        near = obstacle_surface_distance(proposed, state.obstacle_pos, state.obstacle_radius)
        reflex = (near <= scenario.uav.avoid_distance).any(axis=2) & active & disp.any(axis=2)
        disp = np.where(reflex[..., None], -disp, disp)
        proposed = old + disp
    else:
        reflex = np.zeros(active.shape, bool)
    border = ((proposed < 0.0) | (proposed >= size)).any(axis=2) & active
    new = np.where(border[..., None], old, proposed)
    flown = np.where(border[..., None], 0.0, disp)
    state.uav_pos = new
    state.uav_vel = flown

    if state.obstacle_pos.shape[1]:
        inside = (obstacle_surface_distance(new, state.obstacle_pos, state.obstacle_radius) <= 0.0).any(axis=2)
    else:
        inside = np.zeros(active.shape, bool)
    collided = (inside | _uav_separation_hits(new, active, scenario.uav.separation)) & active

    cells = cell_index(new, scenario.space.cell_size, scenario.space.grid_shape)
    env = np.broadcast_to(np.arange(state.n_envs)[:, None], active.shape)
    visit_count = state.visits[env, cells[..., 0], cells[..., 1], cells[..., 2]]
    np.add.at(state.visits, (env[active], cells[..., 0][active], cells[..., 1][active],
                             cells[..., 2][active]), 1)

    newly_found, new_targets, all_found_now = _detect_targets(scenario, state, new, active, rng)
    state.uav_active = active & ~collided
    state.step += 1
    return StepEvents(moved=flown.any(axis=2), reflex=reflex, collided=collided, border=border,
                      visit_count=visit_count, newly_found=newly_found, new_targets=new_targets,
                      all_found_now=all_found_now, displacement=flown)


def _detect_targets(scenario: Scenario, state: WorldState, pos: np.ndarray, active: np.ndarray,
                    rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Radar detection of targets; updates ``state.target_found`` in place."""
    diff = pos[:, :, None, :] - state.target_pos[:, None, :, :]
    in_range = np.einsum("eutk,eutk->eut", diff, diff) <= scenario.uav.radar_range ** 2
    prob = scenario.sensing.target_detection_prob
    detected = in_range & active[..., None]
    if prob < 1.0:
        detected &= rng.random(detected.shape) < prob
    newly_found = detected & ~state.target_found[:, None, :]
    before = state.target_found.all(axis=1)
    state.target_found |= detected.any(axis=1)
    all_found_now = state.target_found.all(axis=1) & ~before
    return newly_found, newly_found.sum(axis=2), all_found_now
