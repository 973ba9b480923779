"""The team pooled over every received peer: a permutation-invariant view for any team size.

The observation's ``peers`` part (:mod:`sim.observation`) shows the M nearest peers, enough to
keep clear of them but blind to the rest of the team: a policy flying 32 UAVs sees 3. A policy
trained with ``--peer-pool`` reads, after that observation (and before any advice,
:mod:`policy.advice`), the part ``peer_pool``: per-peer features averaged over *all* the peers
the UAV received (mean pooling, as in Deep Sets, Zaheer et al. 2017), so it is the same for any
order of the peers and its scale does not grow with the team:

============  ====  =============================================================
name          size  content (world frame)
============  ====  =============================================================
near_sectors  8     fraction of the received peers within ``NEAR_RADARS`` x radar
                    range of the UAV (horizontal distance) in each 45-degree azimuth
                    sector, sector k holding ``atan2(dy, dx)`` in
                    ``[-pi + k pi/4, -pi + (k+1) pi/4)``
far_sectors   8     the same for the peers farther away
mean_offset   3     mean of the peers' relative position / space size (the team's
                    centroid seen from the UAV), in [-1, 1]
count         1     ``log1p(n) / log1p(POOL_COUNT_SCALE)``, clipped to 1 (n received peers)
============  ====  =============================================================

All zeros when no peer is received. The sector fractions sum to 1 otherwise. The learned
network reads the pooled values (the part of the encoder that learns is its first layer), so
one policy trained on teams of 4-16 reads a 32-UAV team in the same terms.

A peer counts as received where ``peer_valid`` says so: in the env every other active UAV, or
with a limited radio (``[comm]``) the ones the UAV heard (:meth:`sim.env.SearchEnv.peer_view`);
in a deployed agent the peers whose team messages it holds (``sitl_bridge.agent.decision``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from sim.appending_env import AppendingEnv
from sim.observation import ObservationLayout
from sim.scenario import Scenario

#: The name of the pooled part of a layout (:func:`pooled_layout`).
PEER_POOL_PART = "peer_pool"
N_SECTORS = 8
#: Values of the pooled part: near and far sectors, mean offset, count.
PEER_POOL_SIZE = 2 * N_SECTORS + 3 + 1
#: Peers within this many radar ranges (horizontally) count as near.
NEAR_RADARS = 2.0
#: The peer count whose ``count`` feature reads 1.
POOL_COUNT_SCALE = 64


def peer_pool_features(scenario: Scenario, own_pos: np.ndarray, peer_pos: np.ndarray,
                       peer_valid: np.ndarray) -> np.ndarray:
    """The pooled part (..., :data:`PEER_POOL_SIZE`) float32 (module docstring).

    own_pos (..., 3) world units; peer_pos (..., P, 3) world units; peer_valid (..., P) bool,
    the received peers (any P >= 0; invalid rows are ignored whatever they hold)."""
    own = np.asarray(own_pos, np.float64)
    peers = np.asarray(peer_pos, np.float64)
    valid = np.asarray(peer_valid, bool)
    if peers.shape[:-1] != valid.shape or own.shape[:-1] != valid.shape[:-1]:
        raise ValueError(f"peer_pool_features: own_pos {own.shape}, peer_pos {peers.shape} and "
                         f"peer_valid {valid.shape} do not line up as (..., 3), (..., P, 3), (..., P)")
    rel = np.where(valid[..., None], peers - own[..., None, :], 0.0)
    n = valid.sum(axis=-1)
    inv_n = np.divide(1.0, n, out=np.zeros(n.shape), where=n > 0)
    angle = np.arctan2(rel[..., 1], rel[..., 0])
    sector = np.minimum(((angle + math.pi) * (N_SECTORS / (2 * math.pi))).astype(np.int64), N_SECTORS - 1)
    near = np.hypot(rel[..., 0], rel[..., 1]) <= NEAR_RADARS * scenario.uav.radar_range
    slot = sector + np.where(near, 0, N_SECTORS)  # (..., P) in 0..2S-1
    one_hot = (slot[..., None] == np.arange(2 * N_SECTORS)) & valid[..., None]
    out = np.empty((*valid.shape[:-1], PEER_POOL_SIZE), np.float32)
    out[..., :2 * N_SECTORS] = one_hot.sum(axis=-2) * inv_n[..., None]
    size = np.asarray(scenario.space.size, np.float64)
    out[..., 2 * N_SECTORS:2 * N_SECTORS + 3] = rel.sum(axis=-2) * inv_n[..., None] / size
    out[..., -1] = np.minimum(np.log1p(n) / math.log1p(POOL_COUNT_SCALE), 1.0)
    return out


def pooled_layout(layout: ObservationLayout) -> ObservationLayout:
    """``layout`` followed by the pooled part (same version: the observation itself is unchanged)."""
    return ObservationLayout(version=layout.version, names=(*layout.names, PEER_POOL_PART),
                             sizes=(*layout.sizes, PEER_POOL_SIZE))


def with_peer_pool(env: Any, obs: np.ndarray) -> np.ndarray:
    """``obs`` (E, U, D) of a batched env's current state with the pooled part appended:
    (E, U, D + :data:`PEER_POOL_SIZE`) float32, from the peers each UAV receives there
    (:meth:`sim.env.SearchEnv.peer_view`)."""
    peer_pos, peer_valid = env.peer_view()
    pooled = peer_pool_features(env.scenario, env.state.uav_pos, peer_pos, peer_valid)
    return np.concatenate([np.asarray(obs, np.float32), pooled], axis=-1)


class PeerPooledEnv(AppendingEnv):
    """A batched env whose observations carry the pooled part (module docstring) after the
    env's own: ``(E, U, D + PEER_POOL_SIZE)``; an :class:`policy.advice.AdvisedEnv` around it
    appends the advice after that."""

    def __init__(self, env: Any) -> None:
        super().__init__(env, pooled_layout(env.layout))

    def extend(self, obs: np.ndarray) -> np.ndarray:
        return with_peer_pool(self.env, obs)
