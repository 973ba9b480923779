"""Compiled mirror of ``SearchEnv.observe``: the radar (:func:`sim.sensing.sense_obstacles`) and
the observation builder (:func:`sim.observation.build_observations`, layout version 3) in one
pass over the UAVs, writing (E, U, D) float32.

As in :mod:`sim.compiled.step_kernel`, each number is computed with the reference's operations
in its order (float64 features cast to float32 once, then clipped in float32; noise scaled in
float32 and added to the float64 truth; nearest-first selection as a stable sort), so the
results are the same bits. The radar's random numbers come in as arrays the caller drew with
the reference's Generator calls; the unvisited-direction fractions come in computed by the
reference's own matrix product (BLAS sums in an order of its own). All callees live in this
file (numba's disk cache tracks the compiled function's file only).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: Features per obstacle and per peer in layout version 2.
OBSTACLE_FEATURES = 8
PEER_FEATURES = 8


@njit(cache=True)
def _obstacle_rows(e: int, u: int, world: tuple, radar: tuple, scales: tuple, feat: np.ndarray,
                   key: np.ndarray, rel: np.ndarray) -> None:
    """Radar returns of UAV u of world e for every obstacle and their features (N, 8) with
    their sort keys (N,) (surface distance, inf when not detected); rel (3,) scratch."""
    uav_pos, _, uav_active, obstacle_pos, obstacle_vel, obstacle_radius = world[:6]
    radar_range, use_prob, prob, uniforms, noise, pos_row, vel_row, pos_sigma, vel_sigma = radar
    inv_speed, inv_radar = scales[2], scales[3]
    for o in range(obstacle_pos.shape[1]):
        to_uav = math.sqrt(_sq3(obstacle_pos[e, o, 0] - uav_pos[e, u, 0], obstacle_pos[e, o, 1] - uav_pos[e, u, 1],
                                obstacle_pos[e, o, 2] - uav_pos[e, u, 2])) - obstacle_radius[e, o]
        valid = to_uav <= radar_range and uav_active[e, u]
        if use_prob:
            valid &= uniforms[o, u, e] < prob
        for j in range(3):
            seen = obstacle_pos[e, o, j]
            if pos_row >= 0:
                seen = noise[pos_row, j, o, u, e] * pos_sigma + seen
            rel[j] = seen - uav_pos[e, u, j]
        surface = math.sqrt(_sq3(rel[0], rel[1], rel[2])) - obstacle_radius[e, o]
        flag = 1.0 if valid else 0.0
        per_radar = flag * inv_radar
        for j in range(3):
            velocity = obstacle_vel[e, o, j]
            if vel_row >= 0:
                velocity = noise[vel_row, j, o, u, e] * vel_sigma + velocity
            feat[o, j] = np.float32(rel[j] * per_radar)
            feat[o, 3 + j] = np.float32(velocity * (flag * inv_speed))
        feat[o, 6] = _clip1(np.float32(surface * per_radar))
        feat[o, 7] = np.float32(flag)
        key[o] = surface if valid else np.inf


@njit(cache=True)
def _peer_rows(e: int, u: int, uav_pos: np.ndarray, team: tuple, scales: tuple, feat: np.ndarray,
               key: np.ndarray) -> None:
    """Features (U-1, 8) of the other UAVs of world e as UAV u knows them (team: peer_pos
    (E,U,U,3), peer_valid (E,U,U)), peers in index order, and their sort keys (distance, inf for
    a peer not present)."""
    peer_pos, peer_valid = team[2], team[3]
    inv_size, inv_radar, separation = scales[1], scales[3], scales[4]
    row = 0
    for p in range(uav_pos.shape[1]):
        if p == u:
            continue
        r0, r1, r2 = (peer_pos[e, u, p, 0] - uav_pos[e, u, 0], peer_pos[e, u, p, 1] - uav_pos[e, u, 1],
                      peer_pos[e, u, p, 2] - uav_pos[e, u, 2])
        distance = math.sqrt(_sq3(r0, r1, r2))
        flag = 1.0 if peer_valid[e, u, p] else 0.0
        per_radar = flag * inv_radar
        for j, r in enumerate((r0, r1, r2)):
            feat[row, j] = np.float32(r * (flag * inv_size[j]))
            feat[row, 3 + j] = _clip1(np.float32(r * per_radar))
        feat[row, 6] = _clip1(np.float32((distance - separation) * per_radar))
        feat[row, 7] = np.float32(flag)
        key[row] = distance if peer_valid[e, u, p] else np.inf
        row += 1


@njit(cache=True)
def _sq3(x: float, y: float, z: float) -> float:
    return (x * x + y * y) + z * z


@njit(cache=True)
def _clip1(x: np.float32) -> np.float32:
    """np.minimum(x, 1) then np.maximum(x, -1), in float32 (NaN stays NaN)."""
    x = np.float32(1.0) if x > 1.0 else x
    return np.float32(-1.0) if x < -1.0 else x


@njit(cache=True)
def _nearest_first(feat: np.ndarray, key: np.ndarray, k: int, out: np.ndarray, start: int) -> None:
    """The ``k`` rows of ``feat`` (N,F) with the smallest keys, ties by index (a stable sort),
    written from ``out[start]``; zeros past N."""
    N, F = feat.shape
    taken = np.zeros(N, np.bool_)
    for slot in range(min(k, N)):
        best = -1
        for n in range(N):
            if not taken[n] and (best < 0 or key[n] < key[best]):
                best = n
        taken[best] = True
        for f in range(F):
            out[start + slot * F + f] = feat[best, f]
    for i in range(min(k, N) * F, k * F):
        out[start + i] = 0.0


@njit(cache=True)
def _visit_rows(g: int, pos: np.ndarray, code: np.ndarray, fractions: np.ndarray, cell_size: float,
                out: np.ndarray, patch_start: int, dir_start: int) -> None:
    """The 3x3x3 visit-code patch of team map g around the cell of ``pos`` (3,) and its six
    unvisited fractions (columns 2s, 2s+1 of the cell's x, y and z slabs s)."""
    gx, gy, gz = code.shape[1] - 2, code.shape[2] - 2, code.shape[3] - 2
    cx = min(max(int(pos[0] / cell_size), 0), gx - 1)
    cy = min(max(int(pos[1] / cell_size), 0), gy - 1)
    cz = min(max(int(pos[2] / cell_size), 0), gz - 1)
    i = patch_start
    for dx in range(3):
        for dy in range(3):
            for dz in range(3):
                out[i] = code[g, cx + dx, cy + dy, cz + dz]
                i += 1
    for a, slab in enumerate((cx, gx + cy, gx + gy + cz)):
        out[dir_start + 2 * a] = fractions[g, 2 * slab]
        out[dir_start + 2 * a + 1] = fractions[g, 2 * slab + 1]


@njit(cache=True)
def observe_worlds(world: tuple, team: tuple, step: np.ndarray, radar: tuple, scales: tuple,
                   starts: np.ndarray, counts: tuple, code: np.ndarray, fractions: np.ndarray, blocks: np.ndarray,
                   inv_block_size: np.ndarray, out: np.ndarray) -> None:
    """Observations (E,U,D) float32 into ``out``.

    world: (uav_pos, uav_vel, uav_active, obstacle_pos, obstacle_vel, obstacle_radius);
    team: what each UAV knows of its team, (grid (E,U) int: the row of code, fractions and blocks
    holding its team map, found (E,U,T) bool, peer_pos (E,U,U,3), peer_valid (E,U,U) bool);
    step (E,) int32; radar: (radar_range, detection prob < 1, prob as
    float32, uniforms (O,U,E) float32, noise (n,3,O,U,E) float32, noise row of the position
    and of the velocity (-1: noiseless), their sigmas as float32); scales: (pos_scale (3,) =
    2/size, inv_size (3,), 1/speed, 1/radar_range, separation, 1/T, cell_size); starts: where
    own_pos, own_vel, obstacles, found_fraction, time_fraction, visit_patch, unvisited_dir,
    coverage_blocks and peers begin; counts: (K obstacles, M peers); code the visit code
    (E,gx+2,gy+2,gz+2); fractions (E, 2(gx+gy+gz)) = unvisited slabs @ direction matrix;
    blocks (E,16) the unvisited columns per block and inv_block_size (16,) float32."""
    uav_pos, uav_vel = world[0], world[1]
    grid, found = team[0], team[1]
    E, U = uav_pos.shape[0], uav_pos.shape[1]
    n_obstacles, n_targets = world[3].shape[1], found.shape[2]
    pos_scale, inv_speed, inv_time_limit, cell_size = scales[0], scales[2], scales[5], scales[6]
    obstacle_feat, obstacle_key = np.empty((n_obstacles, OBSTACLE_FEATURES), np.float32), np.empty(n_obstacles)
    peer_feat, peer_key = np.empty((max(U - 1, 0), PEER_FEATURES), np.float32), np.empty(max(U - 1, 0))
    rel = np.empty(3)
    for e in range(E):
        time_fraction = np.float32(min(step[e] * inv_time_limit, 2.0))
        for u in range(U):
            known = 0
            for t in range(n_targets):
                known += found[e, u, t]
            row = out[e, u]
            for j in range(3):
                row[starts[0] + j] = np.float32(uav_pos[e, u, j] * pos_scale[j] - 1.0)
                row[starts[1] + j] = np.float32(uav_vel[e, u, j] * inv_speed)
            _obstacle_rows(e, u, world, radar, scales, obstacle_feat, obstacle_key, rel)
            _nearest_first(obstacle_feat, obstacle_key, counts[0], row, starts[2])
            row[starts[3]] = np.float32(known / max(n_targets, 1))
            row[starts[4]] = time_fraction
            g = grid[e, u]
            _visit_rows(g, uav_pos[e, u], code, fractions, cell_size, row, starts[5], starts[6])
            for b in range(blocks.shape[1]):
                row[starts[7] + b] = blocks[g, b] * inv_block_size[b]
            _peer_rows(e, u, uav_pos, team, scales, peer_feat, peer_key)
            _nearest_first(peer_feat, peer_key, counts[1], row, starts[8])
