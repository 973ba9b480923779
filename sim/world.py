"""One step of the batched world: obstacles and targets move, UAVs fly their displacement
through the paper's reflex (eq. 14) and border rule (eq. 16), collisions crash UAVs, the
team's visit grid counts cells (eq. 11) and the radar finds targets (eq. 10).

Pure numpy: no I/O, no clock. Randomness comes from the Generator passed in.

Order within a step (documented because reward terms depend on it):

0. UAVs due to fail as planned (``[attrition]``) fail: they land in place, inactive for good,
   not crashed (:func:`sim.attrition.fail_due_uavs`).
1. Obstacles and targets move (:func:`sim.motion.move_objects`); evasive targets flee the UAVs
   they sense (where the UAVs are now) or wander, through the same obstacle reflex as step 2
   (:mod:`sim.evasion`).
2. Each active UAV proposes ``pos + displacement``. If the proposed position comes within
   ``avoid_distance`` (d_s) of an obstacle's surface, kappa1 = 1 and the action is reversed
   (eq. 14): the UAV flies ``pos - displacement`` instead. If that reversed position comes
   within d_s of an obstacle too (the paper leaves this case open; it happens when a moving
   obstacle closes on a UAV that is already leaving), the UAV escapes instead: it flies its
   step length straight away from the centre of the obstacle whose surface is nearest to its
   current position (straight up if it sits on that centre), less any component that would
   leave the space (the agent's ``obstacle_escape`` then its geofence,
   :mod:`sitl_bridge.agent.safety`). Either way kappa1 = 1.
2b. With ``uav.peer_reflex``, other UAVs count as obstacles for the reflex too: an active UAV
   that moves, was not reversed in step 2, and whose proposed position comes within
   ``separation + avoid_distance`` of another active UAV's proposed position, and closer to
   it than the UAV is now, is reversed the same way (kappa1 = 1). One pass, all UAVs at once.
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

from sim.attrition import fail_due_uavs
from sim.cache import per_scenario
from sim.evasion import evade_t
from sim.motion import move_objects
from sim.motion_codes import MOTION_CODES
from sim.reflex import obstacle_reflex_t, pair_sq_distances_t, surface_distances_t
from sim.scenario import Scenario
from sim.state import WorldState

_EVADE = MOTION_CODES["evasive"]


@dataclass
class StepEvents:
    """What happened in one step, per UAV (E,U) unless noted.

    moved: the UAV changed position; reflex: kappa1 (the action was reversed);
    collided: kappa2 (crashed into an obstacle or another UAV this step); border: reset by eq. 16;
    visit_count: n_p before this step; newly_found (E,U,T): targets this UAV found first;
    new_targets (E,U) int: their number; all_found_now (E,): the team completed the search
    this step; displacement (E,U,3): what was flown; cell (E,U) int: the flat visit-grid cell
    (C order over (gx, gy, gz)) each UAV is in after the step (None when not computed);
    failed: the UAV failed as planned at the start of this step (step 0; None when not computed).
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
    cell: np.ndarray | None = None
    failed: np.ndarray | None = None


@dataclass(frozen=True)
class _Constants:
    size_t: np.ndarray  # (3, 1, 1)
    grid_max_t: np.ndarray  # (3, 1, 1)
    cell_strides: tuple[int, int, int]
    n_cells: int
    separation_sq: float
    peer_reflex_sq: float  # (separation + avoid_distance)^2, or -1 when the peer reflex is off
    radar_sq: float
    not_self: np.ndarray  # (U, U, 1) bool, False on the diagonal


@per_scenario
def _constants(scenario: Scenario) -> _Constants:
    gx, gy, gz = scenario.space.grid_shape
    U = scenario.n_uav
    return _Constants(size_t=np.asarray(scenario.space.size, float)[:, None, None],
                      grid_max_t=(np.array([gx, gy, gz], np.intp) - 1)[:, None, None],
                      cell_strides=(gy * gz, gz, 1), n_cells=gx * gy * gz,
                      separation_sq=scenario.uav.separation ** 2,
                      peer_reflex_sq=(scenario.uav.separation + scenario.uav.avoid_distance) ** 2
                      if scenario.uav.peer_reflex and U > 1 else -1.0,
                      radar_sq=scenario.uav.radar_range ** 2,
                      not_self=~np.eye(U, dtype=bool)[:, :, None])


def cell_index(pos: np.ndarray, cell_size: float, grid_shape: tuple[int, int, int]) -> np.ndarray:
    """Integer visit-grid cell (..., 3) of world positions (..., 3), clipped into the grid."""
    idx = np.floor(pos / cell_size).astype(np.int64)
    return np.clip(idx, 0, np.asarray(grid_shape) - 1)


# Kernels below work on "world-last" arrays (see :mod:`sim.reflex`): every loop runs over the
# worlds innermost. Any layout gives the same numbers.

def obstacle_surface_distance(pos: np.ndarray, obstacle_pos: np.ndarray,
                              obstacle_radius: np.ndarray) -> np.ndarray:
    """Distance from UAVs (E,U,3) to obstacle surfaces (E,O,3)/(E,O): (E,U,O), <= 0 inside."""
    return surface_distances_t(pos.T, obstacle_pos.T, obstacle_radius.T).transpose(2, 0, 1)


def _separation_t(dist_sq: np.ndarray, active_t: np.ndarray, separation_sq: float,
                  not_self: np.ndarray) -> np.ndarray:
    """(U,E) bool from UAV-UAV squared distances (U,U,E): within separation of another active
    UAV (the UAV's own activity is applied by the caller)."""
    close = dist_sq <= separation_sq
    close &= active_t[None]
    close &= not_self
    return np.logical_or.reduce(close, axis=1)


def _peer_reflex_t(old: np.ndarray, proposed: np.ndarray, disp: np.ndarray, active: np.ndarray,
                   threshold_sq: float, not_self: np.ndarray) -> np.ndarray:
    """(U,E) bool, step 2b of :func:`step_world`: the active, moving UAV's proposed position
    (3,U,E) comes within sqrt(threshold_sq) of another active UAV's proposed position and
    closer to it than the UAV's old position (3,U,E) is."""
    after = pair_sq_distances_t(proposed, proposed)  # [i, j]: UAV i after, j after
    before = pair_sq_distances_t(old, proposed)  # [i, j]: UAV i now, j after
    close = after <= threshold_sq
    close &= after < before
    close &= active[None]
    close &= not_self
    hit = np.logical_or.reduce(close, axis=1)
    hit &= active
    hit &= np.logical_or.reduce(disp != 0.0, axis=0)
    return hit


def move_world_objects(size: np.ndarray, state: WorldState, rng: np.random.Generator,
                       avoid_distance: float = 0.0) -> None:
    """Step 1 of :func:`step_world`: obstacles, then (if any move) targets, one step, in place.
    ``size`` (3,) is the space in world units. Evasive targets (:mod:`sim.evasion`) flee the
    flying UAVs where ``state.uav_pos`` has them now and avoid obstacles with the reflex at
    ``avoid_distance`` (the scenario's ``uav.avoid_distance``). The autopilot server's world
    uses this too."""
    move_objects(state.obstacle_pos, state.obstacle_vel, state.obstacle_radius, state.obstacle_motion,
                 state.obstacle_speed, state.obstacle_turn_sigma, size, rng,
                 state.obstacle_waypoints, state.obstacle_to_second)
    if state.target_motion.any():
        move_objects(state.target_pos, state.target_vel, np.zeros(state.target_speed.shape),
                     state.target_motion, state.target_speed, state.target_turn_sigma, size, rng)
        evasive = state.target_motion.T == _EVADE
        if evasive.any():
            target_pos, target_vel = state.target_pos.T, state.target_vel.T  # written through
            evade_t(target_pos, target_vel, evasive, state.target_sense_range.T, state.target_flee_speed.T,
                    state.uav_pos.T, state.uav_active.T, state.obstacle_pos.T, state.obstacle_radius.T,
                    avoid_distance, np.asarray(size, float)[:, None, None])


def step_world(scenario: Scenario, state: WorldState, displacement: np.ndarray,
               rng: np.random.Generator, reflex_enabled: bool = True) -> StepEvents:
    """Advance all worlds one step in place. ``displacement`` is (E,U,3) world units per step
    (already limited to the speed by the action set). Returns the step's events.

    Random draws: the moving objects' (:func:`sim.motion.move_objects`), then, when the
    target detection probability is below 1, (U,T,E) float32 uniforms."""
    c = _constants(scenario)
    failed = fail_due_uavs(state)
    move_world_objects(c.size_t[:, 0, 0], state, rng, scenario.uav.avoid_distance)

    active = state.uav_active.T  # (U,E)
    old = state.uav_pos.T  # (3,U,E)
    obstacles, radius = state.obstacle_pos.T, state.obstacle_radius.T  # (3,O,E), (O,E)
    n_obstacles = obstacles.shape[1]
    disp = np.multiply(displacement.T, active, order="C")  # crashed UAVs do not move
    if reflex_enabled and n_obstacles:
        proposed, reflex = obstacle_reflex_t(old, disp, obstacles, radius, scenario.uav.avoid_distance, c.size_t)
    else:
        proposed = old + disp
        reflex = np.zeros(active.shape, bool)
    if c.peer_reflex_sq > 0:
        toward_peer = _peer_reflex_t(old, proposed, disp, active, c.peer_reflex_sq, c.not_self)
        toward_peer &= ~reflex
        if toward_peer.any():
            np.negative(disp, out=disp, where=toward_peer)
            proposed = old + disp
            reflex |= toward_peer
    outside = proposed < 0.0
    outside |= proposed >= c.size_t
    border = np.logical_or.reduce(outside, axis=0)
    border &= active
    if border.any():
        new = np.where(border, old, proposed)
        disp = np.where(border, 0.0, disp)
    else:
        new = proposed
    state.uav_pos = new.T
    state.uav_vel = disp.T

    # Squared distances from the new positions to obstacles, targets and UAVs, in one go.
    targets = state.target_pos.T
    o_end, t_end = n_obstacles, n_obstacles + targets.shape[1]
    dist_sq = pair_sq_distances_t(new, np.concatenate((obstacles, targets, new), axis=1))  # (U, O+T+U, E)
    surface = np.sqrt(dist_sq[:, :o_end])
    surface -= radius[None]
    collided = np.logical_or.reduce(surface <= 0.0, axis=1)
    if new.shape[1] > 1 and c.separation_sq > 0:
        collided |= _separation_t(dist_sq[:, t_end:], active, c.separation_sq, c.not_self)
    collided &= active

    visit_count, cell = _count_visits(scenario, c, state, new, active)
    newly_found, new_targets, all_found_now = _detect_targets(
        scenario, state, dist_sq[:, o_end:t_end] <= c.radar_sq, active, rng)
    state.uav_active = (active & ~collided).T
    state.step += 1
    return StepEvents(moved=np.logical_or.reduce(disp != 0.0, axis=0).T, reflex=reflex.T, collided=collided.T,
                      border=border.T, visit_count=visit_count.T, newly_found=newly_found.transpose(2, 0, 1),
                      new_targets=new_targets.T, all_found_now=all_found_now,
                      displacement=disp.copy().T, cell=cell.T,  # a copy: it must outlive an auto-reset
                      failed=failed)


def _count_visits(scenario: Scenario, c: _Constants, state: WorldState, pos: np.ndarray,
                  active: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """n_p of the cells the UAVs are in (read before this step's visits), then add the visits
    of the active UAVs. pos (3,U,E) in [0, size), active (U,E). Returns (visit_count, flat
    cell within its grid), both (U,E)."""
    cell = (pos / scenario.space.cell_size).astype(np.intp)  # floor: positions are >= 0
    np.minimum(cell, c.grid_max_t, out=cell)
    sx, sy, _ = c.cell_strides
    flat_cell = cell[0] * sx
    flat_cell += cell[1] * sy
    flat_cell += cell[2]
    flat = flat_cell + np.arange(0, state.n_envs * c.n_cells, c.n_cells)
    if not state.visits.flags.c_contiguous:
        raise ValueError("state.visits must be C-contiguous")
    visits = state.visits.reshape(-1)
    visit_count = visits.take(flat)
    np.add.at(visits, flat.reshape(-1), active.reshape(-1).astype(visits.dtype))  # int values: the fast path
    return visit_count, flat_cell


def _detect_targets(scenario: Scenario, state: WorldState, in_range: np.ndarray, active: np.ndarray,
                    rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Radar detection of targets in range (U,T,E) by active UAVs (U,E); updates
    ``state.target_found`` in place. Returns newly_found (U,T,E), their count (U,E) and
    all_found_now (E,)."""
    prob = scenario.sensing.target_detection_prob
    detected = in_range & active[:, None, :]
    if prob < 1.0:
        detected &= rng.random(detected.shape, dtype=np.float32) < prob
    found = state.target_found.T  # (T,E), written through
    newly_found = detected & ~found[None]
    before = found.all(axis=0)
    found |= np.logical_or.reduce(detected, axis=0)
    all_found_now = found.all(axis=0)
    all_found_now &= ~before
    return newly_found, np.add.reduce(newly_found, axis=1, dtype=np.int64), all_found_now
