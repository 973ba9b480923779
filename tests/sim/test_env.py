"""The batched environment: shapes, seeded determinism, auto-reset and the observation layout."""

from __future__ import annotations

import numpy as np
import pytest

from sim.env import SearchEnv
from sim.observation import OBS_LAYOUT_VERSION, observation_layout
from sim.scenario import load_scenario
from tests.conftest import scenario_with


def _rollout(name: str, seed: int, steps: int = 60, n_envs: int = 8):
    scenario = load_scenario(name)
    env = SearchEnv(scenario, n_envs=n_envs, seed=seed)
    obs = [env.reset()]
    rng = np.random.default_rng(123)
    rewards = []
    for _ in range(steps):
        actions = rng.integers(0, env.action_set.n, size=(n_envs, env.n_uav))
        o, r, *_ = env.step(actions)
        obs.append(o)
        rewards.append(r)
    return np.stack(obs), np.stack(rewards), env


@pytest.mark.parametrize("name", ["paper", "paper-random", "large"])
def test_seeded_runs_repeat_exactly_and_seeds_differ(name: str) -> None:
    obs_a, rew_a, env = _rollout(name, seed=5)
    obs_b, rew_b, _ = _rollout(name, seed=5)
    obs_c, _, _ = _rollout(name, seed=6)
    assert np.array_equal(obs_a, obs_b) and np.array_equal(rew_a, rew_b)
    assert not np.array_equal(obs_a, obs_c)
    assert obs_a.shape[1:] == (8, env.n_uav, env.obs_dim) and obs_a.dtype == np.float32
    assert np.all(np.isfinite(obs_a)) and np.abs(obs_a).max() <= 2.5


def test_random_layout_differs_between_episodes_and_keeps_clearance() -> None:
    scenario = load_scenario("paper-random")
    env = SearchEnv(scenario, n_envs=64, seed=0)
    env.reset()
    targets = env.state.target_pos
    assert len({tuple(np.round(t[0], 6)) for t in targets}) == 64
    starts = np.asarray(scenario.uav.starts)
    d = np.linalg.norm(env.state.obstacle_pos[:, :, None] - starts[None, None], axis=-1)
    assert np.all(d - env.state.obstacle_radius[..., None] >= scenario.random_layout.clearance - 1e-9)


def test_auto_reset_reports_metrics_and_restarts() -> None:
    scenario = scenario_with("paper", sensing={"target_detection_prob": 1.0})
    env = SearchEnv(scenario, n_envs=4, seed=1)
    env.reset()
    north = np.zeros((4, 4), np.int64)  # paper5 action 0 = +Y: the targets lie north
    for _ in range(scenario.episode.max_steps):
        _, _, term, _, info = env.step(north)
        if "episode" in info:
            break
    ep = info["episode"]
    assert term.all() and ep["success"].all() and np.all(ep["targets_found"] == 3)
    assert np.all(ep["steps_to_find_all"] == ep["steps"])
    assert np.all(ep["path_length"] > 0) and np.all((ep["coverage"] > 0) & (ep["coverage"] < 1))
    assert np.all(env.state.step == 0) and not env.state.target_found.any()
    assert np.allclose(env.state.uav_pos, np.asarray(scenario.uav.starts))


def test_observation_layout_is_versioned_and_matches_state() -> None:
    scenario = load_scenario("paper")
    layout = observation_layout(scenario)
    assert layout.version == OBS_LAYOUT_VERSION and layout.dim == 105
    env = SearchEnv(scenario, n_envs=1, seed=0)
    obs = env.reset()[0]
    own = obs[:, layout.slice("own_pos")]
    assert np.allclose((own + 1) / 2 * np.array([14, 14, 3]), np.asarray(scenario.uav.starts), atol=1e-5)
    patch = obs[:, layout.slice("visit_patch")].reshape(4, 3, 3, 3)
    assert np.all(patch[:, :, :, 2] == -1.0), "at z = 2 (top cell row) the cells above are walls"
    assert np.all(patch[:, :, :, :2] == 0.0), "nothing visited yet"
    # Nothing visited: every direction that has cells is fully unexplored; none lie above.
    assert np.allclose(obs[:, layout.slice("unvisited_dir")], [[1, 1, 1, 1, 0, 1]] * 4)
    assert np.all(obs[:, layout.slice("coverage_blocks")] == 1.0), "no column searched yet"
    after = env.step(np.zeros((1, 4), np.int64))[0][0]  # a1 = +Y: every UAV enters a fresh column
    blocks = after[:, layout.slice("coverage_blocks")]
    assert np.all(blocks[0] == blocks) and 0.5 < blocks.mean() < 1.0, "one shared team map, some columns gone"
    peers = obs[:, layout.slice("peers")].reshape(4, 3, 8)
    assert np.all(peers[:, :, 7] == 1.0)
    assert np.isclose(peers[0, 0, 0] * 14, 3.5), "nearest peer of UAV 0 is 3.5 units east"
    radar = scenario.uav.radar_range
    assert np.isclose(peers[0, 0, 3], min(3.5 / radar, 1.0)), "close-range view: rel / radar, clipped"
    assert np.isclose(peers[0, 0, 6], min((3.5 - scenario.uav.separation) / radar, 1.0))


def test_bad_actions_are_rejected() -> None:
    env = SearchEnv(load_scenario("paper"), n_envs=2, seed=0)
    env.reset()
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros((2, 3), np.int64))
    with pytest.raises(ValueError, match="out of range"):
        env.step(np.full((2, 4), 9))
