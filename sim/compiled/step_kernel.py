"""Compiled mirror of one batched env step: world, reward, episode sums and visit views.

:func:`step_worlds` does for E worlds what ``SearchEnv.step`` does through numpy, in the same
order: :func:`sim.world.step_world` (the motion of :mod:`sim.motion`, the obstacle and peer
reflexes of eq. 14, the border rule of eq. 16, collisions, visit counts, target detection),
the reward of :mod:`sim.reward` (eq. 10-19), the running sums of
:class:`sim.metrics.EpisodeTracker` and the visit views of :class:`sim.visits.VisitViews`.

Every float is computed with the reference's operations in the reference's order, so the two
give the same bits: sums of squares as (x^2 + y^2) + z^2, float32 draws compared with float32
probabilities (numpy casts the Python float to the array's float32), and log(n_p + 1) looked up
in a table numpy computed (numpy's SIMD log and libm's may differ in the last bit). The numpy
code stays the reference; tests/sim/test_compiled_env.py checks the equality.

Arrays are indexed logically ([e, u, axis]) whatever their memory layout. Random numbers come
in as arrays the caller drew with exactly the reference's Generator calls
(:mod:`sim.compiled.stepper`); nothing here draws.

Every function the entry points call lives in this file: numba's disk cache (``cache=True``)
notices changes to the file of the function it compiled, not to the files of its callees.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from sim.motion_codes import MOTION_CODES
from sim.visits import BLOCKS_PER_AXIS, VISIT_CODE_LUT  # globals: numba compiles them in as constants

_BOUNCE = MOTION_CODES["bounce"]
_PATROL = MOTION_CODES["patrol"]
_WALK = MOTION_CODES["random_walk"]
_EVADE = MOTION_CODES["evasive"]


class WorldArrays(NamedTuple):
    """The :class:`~sim.state.WorldState` arrays as the kernel takes them, one field per state
    field, same names, same order (:mod:`sim.compiled.stepper` checks it)."""

    uav_pos: np.ndarray
    uav_vel: np.ndarray
    uav_active: np.ndarray
    uav_failed: np.ndarray
    uav_failure_step: np.ndarray
    obstacle_pos: np.ndarray
    obstacle_vel: np.ndarray
    obstacle_radius: np.ndarray
    obstacle_motion: np.ndarray
    obstacle_speed: np.ndarray
    obstacle_turn_sigma: np.ndarray
    obstacle_waypoints: np.ndarray
    obstacle_to_second: np.ndarray
    target_pos: np.ndarray
    target_vel: np.ndarray
    target_found: np.ndarray
    target_motion: np.ndarray
    target_speed: np.ndarray
    target_turn_sigma: np.ndarray
    target_sense_range: np.ndarray
    target_flee_speed: np.ndarray
    visits: np.ndarray
    step: np.ndarray


class EventArrays(NamedTuple):
    """What one step writes per UAV, (E,U) unless noted: the fields of
    :class:`sim.world.StepEvents` plus ``active_before`` (flying at the start of the step, after
    the planned failures of step 0)."""

    active_before: np.ndarray
    moved: np.ndarray
    reflex: np.ndarray
    collided: np.ndarray
    border: np.ndarray
    visit_count: np.ndarray  # int32
    newly_found: np.ndarray  # (E,U,T)
    new_targets: np.ndarray  # int64
    all_found_now: np.ndarray  # (E,)
    displacement: np.ndarray  # (E,U,3)
    cell: np.ndarray  # intp
    failed: np.ndarray


@njit(cache=True)
def _sq(ax: float, ay: float, az: float, bx: float, by: float, bz: float) -> float:
    """|a - b|^2 summed x, y, z in that order (as :func:`sim.reflex.pair_sq_distances_t`)."""
    dx, dy, dz = ax - bx, ay - by, az - bz
    return (dx * dx + dy * dy) + dz * dz


@njit(cache=True)
def baked_constants() -> tuple:
    """The other modules' constants compiled into the cached kernels (motion codes, blocks per
    axis, the visit-code table), for :mod:`sim.compiled.stepper` to compare with today's."""
    return _BOUNCE, _PATROL, _WALK, _EVADE, BLOCKS_PER_AXIS, VISIT_CODE_LUT.copy()


@njit(cache=True)
def motion_counts(obstacle_motion: np.ndarray, target_motion: np.ndarray) -> tuple[int, int]:
    """Random-walking obstacles and targets (E,O)/(E,T), evasive targets included: the rows of
    normals step 1 draws."""
    n_obstacles = 0
    for m in obstacle_motion.flat:
        n_obstacles += m == _WALK
    n_targets = 0
    for m in target_motion.flat:
        n_targets += m == _WALK or m == _EVADE  # noqa: PLR1714 - what numba compiles best
    return n_obstacles, n_targets


@njit(cache=True)
def discrete_displacement(actions: np.ndarray, directions: np.ndarray, speed: float, out: np.ndarray) -> int:
    """``directions[actions] * speed`` into ``out`` (E,U,3); returns 0, or 1 (nothing written)
    when an action lies outside [0, n)."""
    E, U = actions.shape
    n = directions.shape[0]
    for e in range(E):
        for u in range(U):
            if actions[e, u] < 0 or actions[e, u] >= n:
                return 1
    for e in range(E):
        for u in range(U):
            for j in range(3):
                out[e, u, j] = directions[actions[e, u], j] * speed
    return 0


# ------------------------------------------------------------------ step 0: planned failures

@njit(cache=True)
def _fail_due(world: WorldArrays, failed: np.ndarray) -> None:
    """:func:`sim.attrition.fail_due_uavs`: flying UAVs whose failure step has come fail; failed
    (E,U) is written."""
    for e in range(world.uav_active.shape[0]):
        for u in range(world.uav_active.shape[1]):
            due = world.uav_failure_step[e, u] == world.step[e] and world.uav_active[e, u]
            failed[e, u] = due
            if due:
                world.uav_failed[e, u] = True
                world.uav_active[e, u] = False


# ------------------------------------------------------------------ step 1: obstacles and targets

@njit(cache=True)
def _turn_walkers(vel: np.ndarray, motion: np.ndarray, speed: np.ndarray, sigma: np.ndarray,
                  normals: np.ndarray) -> None:
    """:func:`sim.motion._turn` for the random walkers and evasive objects, row i of ``normals``
    (n,3) for the i-th of them in (e, k) order."""
    i = 0
    for e in range(motion.shape[0]):
        for k in range(motion.shape[1]):
            if motion[e, k] != _WALK and motion[e, k] != _EVADE:
                continue
            scale = sigma[e, k] * speed[e, k]
            t0 = vel[e, k, 0] + normals[i, 0] * scale
            t1 = vel[e, k, 1] + normals[i, 1] * scale
            t2 = vel[e, k, 2] + normals[i, 2] * scale
            norm = math.sqrt((t0 * t0 + t1 * t1) + t2 * t2)
            norm = norm if norm >= 1e-12 else 1e-12
            vel[e, k, 0] = t0 / norm * speed[e, k]
            vel[e, k, 1] = t1 / norm * speed[e, k]
            vel[e, k, 2] = t2 / norm * speed[e, k]
            i += 1


@njit(cache=True)
def _move_free(pos: np.ndarray, vel: np.ndarray, radius: np.ndarray, motion: np.ndarray, size: np.ndarray) -> None:
    """Bounce and random-walk objects fly their velocity and are mirrored at the walls
    (:func:`sim.motion._reflect`, clip included)."""
    for e in range(motion.shape[0]):
        for k in range(motion.shape[1]):
            if motion[e, k] != _BOUNCE and motion[e, k] != _WALK:
                continue
            lo = radius[e, k]
            for j in range(3):
                p = pos[e, k, j] + vel[e, k, j]
                hi = size[j] - lo
                below, above = p < lo, p > hi
                if below:
                    p = 2 * lo - p
                if above:
                    p = 2 * hi - p
                if below or above:
                    vel[e, k, j] = vel[e, k, j] * -1.0
                top = hi if hi > lo else lo
                p = p if p > lo else lo
                pos[e, k, j] = p if p < top else top


@njit(cache=True)
def _patrol(pos: np.ndarray, vel: np.ndarray, speed: np.ndarray, waypoints: np.ndarray, to_second: np.ndarray,
            motion: np.ndarray) -> None:
    """:func:`sim.motion._patrol`: patrolling objects head for their waypoint, turning round on
    arrival."""
    for e in range(motion.shape[0]):
        for k in range(motion.shape[1]):
            if motion[e, k] != _PATROL:
                continue
            w = 1 if to_second[e, k] else 0
            d0 = waypoints[e, k, w, 0] - pos[e, k, 0]
            d1 = waypoints[e, k, w, 1] - pos[e, k, 1]
            d2 = waypoints[e, k, w, 2] - pos[e, k, 2]
            dist = math.sqrt((d0 * d0 + d1 * d1) + d2 * d2)
            step = speed[e, k]
            arrive = dist <= step
            den = dist if dist >= 1e-12 else 1e-12
            for j, d in enumerate((d0, d1, d2)):
                here = pos[e, k, j]
                new = waypoints[e, k, w, j] if arrive else here + d / den * step
                vel[e, k, j] = new - here
                pos[e, k, j] = new
            to_second[e, k] = to_second[e, k] != arrive


@njit(cache=True)
def _move_objects(pos: np.ndarray, vel: np.ndarray, radius: np.ndarray, motion: np.ndarray, speed: np.ndarray,
                  sigma: np.ndarray, size: np.ndarray, normals: np.ndarray, waypoints: np.ndarray,
                  to_second: np.ndarray) -> None:
    """:func:`sim.motion.move_objects`: walkers turn, free objects fly and bounce, patrols go on."""
    _turn_walkers(vel, motion, speed, sigma, normals)
    _move_free(pos, vel, radius, motion, size)
    _patrol(pos, vel, speed, waypoints, to_second, motion)


@njit(cache=True)
def _evade(world: WorldArrays, size: np.ndarray, avoid: float) -> None:
    """:func:`sim.evasion.evade_t`: evasive targets flee the flying UAVs they sense (or wander
    along their turned heading), through the UAVs' obstacle reflex, components leaving the
    space dropped."""
    target_pos, target_vel, motion = world.target_pos, world.target_vel, world.target_motion
    uav_pos, uav_active = world.uav_pos, world.uav_active
    obstacle_pos, obstacle_radius = world.obstacle_pos, world.obstacle_radius
    T, U = target_pos.shape[1], uav_pos.shape[1]
    disp, proposed = np.zeros((T, 3)), np.zeros((T, 3))
    for e in range(target_pos.shape[0]):
        for t in range(T):
            if motion[e, t] != _EVADE:
                continue
            range_sq = world.target_sense_range[e, t] * world.target_sense_range[e, t]
            a0, a1, a2 = 0.0, 0.0, 0.0
            fleeing = False
            for u in range(U):
                d0 = target_pos[e, t, 0] - uav_pos[e, u, 0]
                d1 = target_pos[e, t, 1] - uav_pos[e, u, 1]
                d2 = target_pos[e, t, 2] - uav_pos[e, u, 2]
                dist_sq = (d0 * d0 + d1 * d1) + d2 * d2
                if dist_sq <= range_sq and uav_active[e, u]:
                    fleeing = True
                    if dist_sq > 0.0:
                        a0 += d0 / dist_sq
                        a1 += d1 / dist_sq
                        a2 += d2 / dist_sq
            if fleeing:
                norm = math.sqrt((a0 * a0 + a1 * a1) + a2 * a2)
                speed = world.target_flee_speed[e, t]
                if norm > 1e-12:
                    disp[t, 0], disp[t, 1], disp[t, 2] = a0 / norm * speed, a1 / norm * speed, a2 / norm * speed
                else:
                    disp[t, 0], disp[t, 1], disp[t, 2] = 0.0, 0.0, 0.0
            else:
                for j in range(3):
                    disp[t, j] = target_vel[e, t, j]
            moving = False
            for j in range(3):
                proposed[t, j] = target_pos[e, t, j] + disp[t, j]
                moving |= disp[t, j] != 0.0
            if moving and _near_obstacle(e, proposed[t, 0], proposed[t, 1], proposed[t, 2], obstacle_pos,
                                         obstacle_radius, avoid):
                for j in range(3):
                    disp[t, j] = -disp[t, j]
                    proposed[t, j] = target_pos[e, t, j] + disp[t, j]
                if _near_obstacle(e, proposed[t, 0], proposed[t, 1], proposed[t, 2], obstacle_pos, obstacle_radius,
                                  avoid):
                    _escape(e, t, target_pos, obstacle_pos, obstacle_radius, size, disp, proposed)
            for j in range(3):
                reached = target_pos[e, t, j] + disp[t, j]
                if reached < 0.0 or reached >= size[j]:
                    disp[t, j] = 0.0
            for j in range(3):
                target_pos[e, t, j] = target_pos[e, t, j] + disp[t, j]
                target_vel[e, t, j] = disp[t, j]


# ------------------------------------------------------------------ steps 2-6: the UAVs

@njit(cache=True)
def _propose(e: int, displacement: np.ndarray, old: np.ndarray, active: np.ndarray, obstacle_pos: np.ndarray,
             obstacle_radius: np.ndarray, avoid: float, reflex_on: bool, size: np.ndarray, disp: np.ndarray,
             proposed: np.ndarray, reflex: np.ndarray) -> None:
    """Step 2 for world e: crashed UAVs do not move, proposals near an obstacle are reversed
    (or escape, :func:`_escape`). size (3,) the space; disp, proposed (U,3) scratch; reflex (E,U)
    written."""
    for u in range(old.shape[1]):
        flying = 1.0 if active[e, u] else 0.0
        moving = False
        for j in range(3):
            disp[u, j] = displacement[e, u, j] * flying
            proposed[u, j] = old[e, u, j] + disp[u, j]
            moving |= disp[u, j] != 0.0
        near = reflex_on and _near_obstacle(e, proposed[u, 0], proposed[u, 1], proposed[u, 2], obstacle_pos,
                                            obstacle_radius, avoid)
        reflex[e, u] = near and moving
        if near and moving:
            for j in range(3):
                disp[u, j] = -disp[u, j]
                proposed[u, j] = old[e, u, j] + disp[u, j]
            if _near_obstacle(e, proposed[u, 0], proposed[u, 1], proposed[u, 2], obstacle_pos, obstacle_radius,
                              avoid):
                _escape(e, u, old, obstacle_pos, obstacle_radius, size, disp, proposed)


@njit(cache=True)
def _surface(e: int, o: int, x: float, y: float, z: float, obstacle_pos: np.ndarray,
             obstacle_radius: np.ndarray) -> float:
    """Distance from (x, y, z) to the surface of obstacle o of world e (<= 0 inside)."""
    return math.sqrt(_sq(x, y, z, obstacle_pos[e, o, 0], obstacle_pos[e, o, 1], obstacle_pos[e, o, 2])) \
        - obstacle_radius[e, o]


@njit(cache=True)
def _near_obstacle(e: int, x: float, y: float, z: float, obstacle_pos: np.ndarray, obstacle_radius: np.ndarray,
                   within: float) -> bool:
    """Whether (x, y, z) lies within ``within`` of an obstacle surface of world e."""
    near = False
    for o in range(obstacle_pos.shape[1]):
        near |= _surface(e, o, x, y, z, obstacle_pos, obstacle_radius) <= within
    return near


@njit(cache=True)
def _escape(e: int, u: int, old: np.ndarray, obstacle_pos: np.ndarray, obstacle_radius: np.ndarray,
            size: np.ndarray, disp: np.ndarray, proposed: np.ndarray) -> None:
    """Step 2's escape for UAV u of world e (:func:`sim.reflex.escape_t`): its step length
    straight away from the centre of the obstacle whose surface is nearest (up if on it), less
    any component that would leave the space (3,)."""
    best, nearest = math.inf, 0
    for o in range(obstacle_pos.shape[1]):
        surface = _surface(e, o, old[e, u, 0], old[e, u, 1], old[e, u, 2], obstacle_pos, obstacle_radius)
        if surface < best:
            best, nearest = surface, o
    ax = old[e, u, 0] - obstacle_pos[e, nearest, 0]
    ay = old[e, u, 1] - obstacle_pos[e, nearest, 1]
    az = old[e, u, 2] - obstacle_pos[e, nearest, 2]
    norm = math.sqrt((ax * ax + ay * ay) + az * az)
    step = math.sqrt((disp[u, 0] * disp[u, 0] + disp[u, 1] * disp[u, 1]) + disp[u, 2] * disp[u, 2])
    if norm <= 1e-9:
        disp[u, 0], disp[u, 1], disp[u, 2] = 0.0, 0.0, step
    else:
        disp[u, 0], disp[u, 1], disp[u, 2] = ax / norm * step, ay / norm * step, az / norm * step
    for j in range(3):
        reached = old[e, u, j] + disp[u, j]
        if reached < 0.0 or reached >= size[j]:
            disp[u, j] = 0.0
        proposed[u, j] = old[e, u, j] + disp[u, j]


@njit(cache=True)
def _peer_reflex(e: int, old: np.ndarray, active: np.ndarray, threshold_sq: float, disp: np.ndarray,
                 proposed: np.ndarray, reflex: np.ndarray) -> None:
    """Step 2b for world e (:func:`sim.world._peer_reflex_t`): one pass over all UAVs' proposals,
    then the hits are reversed."""
    U = old.shape[1]
    hits = np.zeros(U, np.bool_)
    for i in range(U):
        if not active[e, i] or reflex[e, i] or (disp[i, 0] == 0.0 and disp[i, 1] == 0.0 and disp[i, 2] == 0.0):
            continue
        for j in range(U):
            if j == i or not active[e, j]:
                continue
            after = _sq(proposed[i, 0], proposed[i, 1], proposed[i, 2], proposed[j, 0], proposed[j, 1], proposed[j, 2])
            before = _sq(old[e, i, 0], old[e, i, 1], old[e, i, 2], proposed[j, 0], proposed[j, 1], proposed[j, 2])
            if after <= threshold_sq and after < before:
                hits[i] = True
    for i in range(U):
        if hits[i]:
            reflex[e, i] = True
            for j in range(3):
                disp[i, j] = -disp[i, j]
                proposed[i, j] = old[e, i, j] + disp[i, j]


@njit(cache=True)
def _fly(e: int, uav_pos: np.ndarray, uav_vel: np.ndarray, active: np.ndarray, size: np.ndarray,
         disp: np.ndarray, proposed: np.ndarray, border: np.ndarray, moved: np.ndarray, flown: np.ndarray) -> None:
    """Step 3 for world e: a proposal outside the space is dropped (eq. 16); the state's
    position and velocity and the events' border, moved and displacement are written."""
    for u in range(uav_pos.shape[1]):
        outside = False
        for j in range(3):
            outside |= proposed[u, j] < 0.0 or proposed[u, j] >= size[j]
        reset = outside and active[e, u]
        border[e, u] = reset
        moving = False
        for j in range(3):
            flown[e, u, j] = 0.0 if reset else disp[u, j]
            if not reset:
                uav_pos[e, u, j] = proposed[u, j]
            uav_vel[e, u, j] = flown[e, u, j]
            moving |= flown[e, u, j] != 0.0
        moved[e, u] = moving


@njit(cache=True)
def _collide(e: int, pos: np.ndarray, active: np.ndarray, obstacle_pos: np.ndarray, obstacle_radius: np.ndarray,
             separation_sq: float, collided: np.ndarray) -> None:
    """Step 4 for world e: inside an obstacle or within the separation of another active UAV."""
    U = pos.shape[1]
    for u in range(U):
        hit = _near_obstacle(e, pos[e, u, 0], pos[e, u, 1], pos[e, u, 2], obstacle_pos, obstacle_radius, 0.0)
        if U > 1 and separation_sq > 0:
            for j in range(U):
                if j != u and active[e, j] and _sq(pos[e, u, 0], pos[e, u, 1], pos[e, u, 2], pos[e, j, 0],
                                                   pos[e, j, 1], pos[e, j, 2]) <= separation_sq:
                    hit = True
        collided[e, u] = hit and active[e, u]


@njit(cache=True)
def _count_visits(e: int, pos: np.ndarray, active: np.ndarray, visits: np.ndarray, cell_size: float,
                  visit_count: np.ndarray, cell: np.ndarray, new_column: np.ndarray) -> int:
    """Step 5 for world e: n_p before this step (and, in ``new_column`` (U,), whether no cell of
    the UAV's column had been visited), then the active UAVs' visits are added to ``visits``
    (E,gx,gy,gz). Returns the largest count a visited cell now holds."""
    gx, gy, gz = visits.shape[1], visits.shape[2], visits.shape[3]
    U = pos.shape[1]
    for u in range(U):
        cx = min(int(pos[e, u, 0] / cell_size), gx - 1)
        cy = min(int(pos[e, u, 1] / cell_size), gy - 1)
        cz = min(int(pos[e, u, 2] / cell_size), gz - 1)
        cell[e, u] = (cx * (gy * gz) + cy * gz) + cz
        visit_count[e, u] = visits[e, cx, cy, cz]
        new_column[u] = True
        for z in range(gz):
            new_column[u] &= visits[e, cx, cy, z] == 0
    largest = 0
    for u in range(U):
        f = cell[e, u]
        cx, cy, cz = f // (gy * gz), (f // gz) % gy, f % gz
        if active[e, u]:
            visits[e, cx, cy, cz] += 1
        largest = max(largest, visits[e, cx, cy, cz])
    return largest


@njit(cache=True)
def _detect(e: int, pos: np.ndarray, active: np.ndarray, target_pos: np.ndarray, found: np.ndarray,
            radar_sq: float, use_prob: bool, prob: np.float32, uniforms: np.ndarray, newly_found: np.ndarray,
            new_targets: np.ndarray) -> bool:
    """Step 6 for world e: targets in radar range are detected (with the probability, from the
    (U,T,E) float32 uniforms); updates ``found``; returns whether the team completed now."""
    T = target_pos.shape[1]
    before = True
    for t in range(T):
        before &= found[e, t]
    seen = np.zeros(T, np.bool_)
    for u in range(pos.shape[1]):
        count = 0
        for t in range(T):
            detected = active[e, u] and _sq(pos[e, u, 0], pos[e, u, 1], pos[e, u, 2], target_pos[e, t, 0],
                                            target_pos[e, t, 1], target_pos[e, t, 2]) <= radar_sq
            if use_prob:
                detected &= uniforms[u, t, e] < prob
            newly = detected and not found[e, t]
            newly_found[e, u, t] = newly
            count += newly
            seen[t] |= detected
        new_targets[e, u] = count
    after = True
    for t in range(T):
        found[e, t] |= seen[t]
        after &= found[e, t]
    return after and not before


# ------------------------------------------------------------------ reward, sums, views, ends

@njit(cache=True)
def _reward(e: int, constants: np.ndarray, time_limit: int, step_index: int, all_found_now: bool,
            active: np.ndarray, events: EventArrays, log_table: np.ndarray, reward: np.ndarray, sums: tuple) -> None:
    """Eq. 10-19 for world e (:func:`sim.reward.reward_terms`, :func:`sim.reward.combine`) and
    :meth:`sim.metrics.EpisodeTracker.record`. ``constants``: r0..r6 (r3, r4 zero when
    ablated), delta1..delta5."""
    moved, reflex, collided, border = events.moved, events.reflex, events.collided, events.border
    visit_count, new_targets, flown = events.visit_count, events.new_targets, events.displacement
    returns, collisions, borders, reflexes, path, found_at = sums
    r0, r1, r2, r3, r4, r5, r6 = constants[0], constants[1], constants[2], constants[3], constants[4], \
        constants[5], constants[6]
    late = (1.0 if step_index > time_limit else 0.0) * r6 * 1.0
    for u in range(active.shape[1]):
        mask = 1.0 if active[e, u] else 0.0  # x * 1.0 is x: the reference multiplies only when some crashed
        vc = visit_count[e, u]
        log_n = log_table[vc] if vc < log_table.shape[0] else math.log(vc + 1.0)
        r_f = (new_targets[e, u] * r0 + (1.0 if all_found_now else 0.0) * r1) * mask
        r_s = -log_n * mask
        r_c = ((moved[e, u] * r2 + reflex[e, u] * r3) + collided[e, u] * r4) * mask
        r_o = border[e, u] * r5 * mask
        total = constants[7] * r_f
        total += constants[8] * r_s
        total += constants[9] * r_c
        total += constants[10] * r_o
        total += constants[11] * (late * mask)
        reward[e, u] = np.float32(total)
        returns[e, u] += total
        collisions[e, u] += collided[e, u]
        borders[e, u] += border[e, u]
        reflexes[e, u] += reflex[e, u]
        d0, d1, d2 = flown[e, u, 0], flown[e, u, 1], flown[e, u, 2]
        path[e, u] += math.sqrt((d0 * d0 + d1 * d1) + d2 * d2) * mask
    if all_found_now and math.isnan(found_at[e]):
        found_at[e] = step_index


@njit(cache=True)
def _update_views(e: int, visits: np.ndarray, cell: np.ndarray, first_visit: np.ndarray, new_column: np.ndarray,
                  code: np.ndarray, slabs: np.ndarray, blocks: np.ndarray) -> None:
    """:meth:`sim.visits.VisitViews.entered` for world e: every UAV's cell re-encoded; each
    newly visited cell (first_visit (U,) bool) leaves its x, y and z slab once, and each newly
    visited column (new_column (U,): none of its cells visited before) its block once."""
    gx, gy, gz = visits.shape[1], visits.shape[2], visits.shape[3]
    U = cell.shape[1]
    for u in range(U):
        f = cell[e, u]
        cx, cy, cz = f // (gy * gz), (f // gz) % gy, f % gz
        n = min(max(visits[e, cx, cy, cz], 0), VISIT_CODE_LUT.shape[0] - 1)
        code[e, cx + 1, cy + 1, cz + 1] = VISIT_CODE_LUT[n]
        if not first_visit[u]:
            continue
        claims_cell, claims_column = True, new_column[u]
        for v in range(u + 1, U):
            if first_visit[v]:
                claims_cell &= cell[e, v] != f
                claims_column &= cell[e, v] // gz != f // gz
        if claims_cell:
            slabs[e, cx] -= 1.0
            slabs[e, gx + cy] -= 1.0
            slabs[e, gx + gy + cz] -= 1.0
        if claims_column:
            blocks[e, (cx * BLOCKS_PER_AXIS // gx) * BLOCKS_PER_AXIS + cy * BLOCKS_PER_AXIS // gy] -= 1.0


@njit(cache=True)
def step_worlds(world_arrays: tuple, displacement: np.ndarray, draws: tuple, params: tuple,
                reward_constants: np.ndarray, sums: tuple, views: tuple, event_arrays: tuple, reward: np.ndarray,
                terminated: np.ndarray, truncated: np.ndarray) -> tuple[int, int]:
    """One env step for every world, in place (see the module docstring).

    world_arrays, event_arrays: the fields of :class:`WorldArrays` (the
    :class:`~sim.state.WorldState` arrays) and of :class:`EventArrays`, in field order, as plain
    tuples (numba types a plain tuple at the call 2-3 times faster than a named one), named
    here at once; displacement (E,U,3) as
    the action set gives it; draws: (obstacle normals (n,3), target normals (m,3), target
    uniforms (U,T,E) float32); params: (size (3,), avoid_distance,
    reflex_enabled, peer reflex threshold^2 (<= 0: off), separation^2, radar^2, cell_size,
    target prob < 1, target prob as float32, time_limit_steps, max_steps); sums: the
    tracker's (returns, collisions, borders, reflexes, path, found_at); views: (visit code,
    slabs, blocks, log(n + 1) table); events: filled.
    reward (E,U) float32, terminated and truncated (E,) filled. Returns (worlds that ended,
    largest visit count now in a visited cell)."""
    world = WorldArrays(*world_arrays)
    events = EventArrays(*event_arrays)
    uav_pos, uav_vel, uav_active, visits, step = world.uav_pos, world.uav_vel, world.uav_active, world.visits, \
        world.step
    obstacle_pos, obstacle_radius = world.obstacle_pos, world.obstacle_radius
    target_pos, target_found = world.target_pos, world.target_found
    size, avoid, reflex_on, peer_sq, separation_sq, radar_sq, cell_size, use_prob, prob, time_limit, max_steps = params
    active, reflex, collided, border = events.active_before, events.reflex, events.collided, events.border
    visit_count, cell, all_now = events.visit_count, events.cell, events.all_found_now
    _fail_due(world, events.failed)
    code, slabs, blocks, log_table = views
    _move_objects(obstacle_pos, world.obstacle_vel, obstacle_radius, world.obstacle_motion, world.obstacle_speed,
                  world.obstacle_turn_sigma, size, draws[0], world.obstacle_waypoints, world.obstacle_to_second)
    E, T = target_pos.shape[0], target_pos.shape[1]  # targets: points (radius 0) that never patrol
    _move_objects(target_pos, world.target_vel, np.zeros((E, T)), world.target_motion, world.target_speed,
                  world.target_turn_sigma, size, draws[1], np.zeros((E, T, 2, 3)), np.zeros((E, T), np.bool_))
    _evade(world, size, avoid)
    U = uav_active.shape[1]
    disp, proposed, new_column = np.empty((U, 3)), np.empty((U, 3)), np.empty(U, np.bool_)
    ended, largest = 0, 0
    for e in range(E):
        for u in range(U):
            active[e, u] = uav_active[e, u]
        _propose(e, displacement, uav_pos, active, obstacle_pos, obstacle_radius, avoid, reflex_on, size, disp,
                 proposed, reflex)
        if peer_sq > 0:
            _peer_reflex(e, uav_pos, active, peer_sq, disp, proposed, reflex)
        _fly(e, uav_pos, uav_vel, active, size, disp, proposed, border, events.moved, events.displacement)
        _collide(e, uav_pos, active, obstacle_pos, obstacle_radius, separation_sq, collided)
        largest = max(largest, _count_visits(e, uav_pos, active, visits, cell_size, visit_count, cell, new_column))
        all_now[e] = _detect(e, uav_pos, active, target_pos, target_found, radar_sq, use_prob, prob, draws[2],
                             events.newly_found, events.new_targets)
        flying = False
        for u in range(U):
            uav_active[e, u] = active[e, u] and not collided[e, u]
            flying |= uav_active[e, u]
        step[e] += 1
        _reward(e, reward_constants, time_limit, step[e], all_now[e], active, events, log_table, reward, sums)
        first = np.empty(U, np.bool_)
        for u in range(U):
            first[u] = visit_count[e, u] == 0 and active[e, u]
        _update_views(e, visits, cell, first, new_column, code, slabs, blocks)
        terminated[e] = _all(target_found, e) or not flying
        truncated[e] = step[e] >= max_steps and not terminated[e]
        ended += terminated[e] or truncated[e]
    return ended, largest


@njit(cache=True)
def _all(flags: np.ndarray, e: int) -> bool:
    """Whether every entry of row e of ``flags`` (E,N) is set (True for N = 0)."""
    for t in range(flags.shape[1]):  # noqa: SIM110 - a loop numba compiles (no generator)
        if not flags[e, t]:
            return False
    return True
