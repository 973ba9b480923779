"""The Gymnasium vector view of the task: registered, one sub-env per (world, UAV), the same
observations and rewards as SearchEnv, seeded runs repeat."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest

from sim.env import SearchEnv
from sim.gymnasium_env import ENV_ID, SearchVectorEnv
from sim.scenario import load_scenario


def test_make_vec_builds_one_sub_env_per_uav_of_each_world() -> None:
    envs = gymnasium.make_vec(ENV_ID, num_envs=8, vectorization_mode="vector_entry_point", scenario="paper")
    assert isinstance(envs, SearchVectorEnv) and (envs.n_worlds, envs.n_uav, envs.num_envs) == (2, 4, 8)
    obs, _ = envs.reset(seed=3)
    assert obs.shape == (8, 105) and obs.dtype == np.float32
    assert all(envs.single_observation_space.contains(o) for o in obs)
    assert envs.single_action_space == gymnasium.spaces.Discrete(5)
    obs, reward, terminated, truncated, _ = envs.step(envs.action_space.sample())
    assert obs.shape == (8, 105) and reward.shape == terminated.shape == truncated.shape == (8,)
    with pytest.raises(ValueError, match="multiple of the 4 UAVs"):
        gymnasium.make_vec(ENV_ID, num_envs=6, vectorization_mode="vector_entry_point", scenario="paper")


def test_the_vector_env_is_search_env_flattened_world_major() -> None:
    scenario = load_scenario("paper-random")
    vec, ref = SearchVectorEnv(scenario, n_worlds=3, seed=0, backend="numpy"), SearchEnv(scenario, 3, seed=0,
                                                                                         backend="numpy")
    np.testing.assert_array_equal(vec.reset(seed=5)[0], ref.reset(seed=5).reshape(12, -1))
    rng = np.random.default_rng(0)
    for _ in range(30):
        actions = rng.integers(0, 7, (3, 4))
        obs, reward, terminated, truncated, _ = vec.step(actions.reshape(12))
        r_obs, r_reward, r_term, r_trunc, _ = ref.step(actions)
        np.testing.assert_array_equal(obs, r_obs.reshape(12, -1))
        np.testing.assert_array_equal(reward, r_reward.reshape(12))
        np.testing.assert_array_equal(terminated, np.repeat(r_term, 4))
        np.testing.assert_array_equal(truncated, np.repeat(r_trunc, 4))


def test_seeded_runs_repeat() -> None:
    def run() -> np.ndarray:
        env = SearchVectorEnv("paper", n_worlds=2, seed=1)
        env.reset(seed=9)
        rewards = [env.step(np.full(8, t % 5))[1] for t in range(20)]
        return np.stack(rewards)

    np.testing.assert_array_equal(run(), run())
