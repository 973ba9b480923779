"""The team pooled over every received peer (``sim/peer_pool.py``, ``--peer-pool``): hand-made
geometry, invariance to the peers' order and to the team's size, what the env counts as
received (every other active UAV, or what a limited radio carried), and the wrapped env."""

from __future__ import annotations

import numpy as np
import pytest

from sim.env import SearchEnv
from sim.observation import observation_layout
from sim.peer_pool import N_SECTORS, PEER_POOL_PART, PEER_POOL_SIZE, PeerPooledEnv, peer_pool_features, pooled_layout
from sim.scenario import load_scenario
from tests.conftest import scenario_with

LARGE = load_scenario("large")  # 40 x 40 x 6, radar 3: near means within 6 units horizontally
NEAR, FAR, OFFSET, COUNT = slice(0, N_SECTORS), slice(N_SECTORS, 2 * N_SECTORS), slice(16, 19), 19


def _pool(own, peers, valid=None) -> np.ndarray:
    peers = np.asarray(peers, float).reshape(-1, 3)
    valid = np.ones(len(peers), bool) if valid is None else np.asarray(valid, bool)
    return peer_pool_features(LARGE, np.asarray(own, float), peers, valid)


def test_hand_made_peers_land_in_their_sector_and_ring() -> None:
    own = [20.0, 20.0, 3.0]
    # east and near (angle 0: sector 4 of [-pi, pi) in 8), north-west and far (135 deg: sector 7),
    # straight south and near (-90 deg: sector 2)
    pooled = _pool(own, [[23.0, 20.0, 3.0], [10.0, 30.0, 5.0], [20.0, 15.0, 1.0]])
    assert pooled.shape == (PEER_POOL_SIZE,) and pooled.dtype == np.float32
    expected_near = np.zeros(N_SECTORS)
    expected_near[[4, 2]] = 1 / 3
    expected_far = np.zeros(N_SECTORS)
    expected_far[7] = 1 / 3
    np.testing.assert_allclose(pooled[NEAR], expected_near, atol=1e-7)
    np.testing.assert_allclose(pooled[FAR], expected_far, atol=1e-7)
    np.testing.assert_allclose(pooled[OFFSET], np.array([-7.0, 5.0, 0.0]) / 3 / [40.0, 40.0, 6.0], atol=1e-7)
    assert pooled[COUNT] == pytest.approx(np.log1p(3) / np.log1p(64))
    assert pooled[:2 * N_SECTORS].sum() == pytest.approx(1.0)


def test_no_received_peer_is_all_zeros_and_invalid_rows_are_ignored() -> None:
    own = [5.0, 5.0, 3.0]
    assert not _pool(own, np.zeros((0, 3))).any()
    assert not _pool(own, [[9.0, 9.0, 3.0]], valid=[False]).any()
    garbage = _pool(own, [[6.0, 5.0, 3.0], [np.nan, 1e9, -1e9]], valid=[True, False])
    np.testing.assert_array_equal(garbage, _pool(own, [[6.0, 5.0, 3.0]]))


def test_the_pool_does_not_depend_on_the_peers_order_nor_grow_with_the_team() -> None:
    rng = np.random.default_rng(0)
    own = rng.uniform([0, 0, 0], [40, 40, 6])
    peers = rng.uniform([0, 0, 0], [40, 40, 6], size=(31, 3))
    pooled = _pool(own, peers)
    for _ in range(5):
        np.testing.assert_allclose(_pool(own, peers[rng.permutation(31)]), pooled, atol=1e-6)
    doubled = _pool(own, np.concatenate([peers, peers]))  # the same team picture, twice the UAVs
    np.testing.assert_allclose(doubled[:COUNT], pooled[:COUNT], atol=1e-6)
    assert doubled[COUNT] > pooled[COUNT]
    assert _pool(own, np.repeat(peers, 4, axis=0))[COUNT] == 1.0  # 124 peers: clipped


def test_batched_rows_match_one_row_at_a_time() -> None:
    rng = np.random.default_rng(1)
    own = rng.uniform(0, 6, size=(2, 5, 3))
    peers = rng.uniform(0, 6, size=(2, 5, 7, 3))
    valid = rng.random((2, 5, 7)) < 0.6
    batched = peer_pool_features(LARGE, own, peers, valid)
    assert batched.shape == (2, 5, PEER_POOL_SIZE)
    for e in range(2):
        for u in range(5):
            np.testing.assert_array_equal(batched[e, u], peer_pool_features(LARGE, own[e, u], peers[e, u], valid[e, u]))


def test_shapes_that_do_not_line_up_are_refused_by_name() -> None:
    with pytest.raises(ValueError, match="peer_valid"):
        peer_pool_features(LARGE, np.zeros(3), np.zeros((4, 3)), np.ones(5, bool))


def test_the_env_receives_every_other_active_uav_and_the_wrapper_appends_the_pool() -> None:
    env = SearchEnv(LARGE, n_envs=3, seed=0, backend="numpy")
    wrapped = PeerPooledEnv(env)
    obs = wrapped.reset()
    base = observation_layout(LARGE)
    assert wrapped.layout == pooled_layout(base) and wrapped.layout.names[-1] == PEER_POOL_PART
    assert obs.shape == (3, LARGE.n_uav, base.dim + PEER_POOL_SIZE) and wrapped.obs_dim == obs.shape[-1]
    peer_pos, peer_valid = env.peer_view()
    assert peer_valid.shape == (3, 8, 8) and not peer_valid[:, np.arange(8), np.arange(8)].any()
    assert peer_valid.sum(axis=-1).tolist() == [[7] * 8] * 3
    np.testing.assert_allclose(obs[..., wrapped.layout.slice(PEER_POOL_PART)],
                               peer_pool_features(LARGE, env.state.uav_pos, peer_pos, peer_valid))
    twin = SearchEnv(LARGE, n_envs=3, seed=0, backend="numpy")  # the wrapper leaves the env's own part alone
    twin.reset()
    rng = np.random.default_rng(0)
    for _ in range(3):
        actions = rng.integers(0, env.action_set.n, size=(3, 8))
        obs, *_ = wrapped.step(actions)
        np.testing.assert_array_equal(obs[..., :base.dim], twin.step(actions)[0])
        pooled = obs[..., base.dim:]
        assert np.allclose(pooled[..., :2 * N_SECTORS].sum(axis=-1), 1.0)
    env.state.uav_active[0, 5] = False  # a lost UAV is no longer received by anyone
    assert env.peer_view()[1][0].sum(axis=-1).tolist() == [6, 6, 6, 6, 6, 7, 6, 6]


def test_with_a_limited_radio_only_the_peers_heard_are_pooled() -> None:
    def pair(comm_range: float) -> SearchEnv:
        scenario = scenario_with("paper", uav={"starts": [[3.0, 1.0, 2.0], [9.0, 1.0, 2.0]],
                                               "action_set": "axis6+hover", "peer_reflex": False},
                                 obstacles=[], targets=[{"position": [13.0, 13.0, 1.0]}], comm={"range": comm_range})
        return SearchEnv(scenario, seed=0, backend="numpy")

    north = np.array([[2, 2]])
    for comm_range, heard in ((5.0, False), (6.5, True)):
        env = pair(comm_range)
        wrapped = PeerPooledEnv(env)
        wrapped.reset()
        obs, *_ = wrapped.step(north)
        count = obs[0, :, wrapped.layout.slice(PEER_POOL_PART)][:, COUNT]
        assert (count > 0).tolist() == [heard, heard], comm_range
