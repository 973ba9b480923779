import numpy as np
import pytest

from policy.train.ppo import PPOConfig, blend_team_reward


def test_team_share_blends_each_reward_with_the_mean_of_the_active_uavs():
    reward = np.array([[10.0, 0.0, -2.0], [4.0, 8.0, 0.0]])
    active = np.array([[True, True, True], [True, True, False]])
    blended = blend_team_reward(reward, active, 0.5)
    team = np.array([8.0 / 3.0, 6.0])
    expected = np.array([[0.5 * 10 + 0.5 * team[0], 0.5 * 0 + 0.5 * team[0], 0.5 * -2 + 0.5 * team[0]],
                         [0.5 * 4 + 0.5 * team[1], 0.5 * 8 + 0.5 * team[1], 0.0]])
    np.testing.assert_allclose(blended, expected)
    # The blend moves reward between UAVs but keeps the team's total.
    np.testing.assert_allclose(blended[active].sum(), reward[active].sum())


def test_team_share_zero_is_the_papers_per_uav_reward_and_full_share_is_the_mean():
    rng = np.random.default_rng(3)
    reward = rng.normal(size=(4, 5))
    active = rng.random((4, 5)) < 0.8
    active[0] = False
    assert blend_team_reward(reward, active, 0.0) is reward
    full = blend_team_reward(reward, active, 1.0)
    for env in range(1, 4):
        if active[env].any():
            np.testing.assert_allclose(full[env][active[env]], reward[env][active[env]].mean())
    np.testing.assert_array_equal(full[0], reward[0])


@pytest.mark.parametrize("share", [-0.1, 1.5])
def test_team_share_outside_zero_to_one_is_refused(share):
    with pytest.raises(ValueError, match="team_reward"):
        PPOConfig(team_reward=share)


def test_a_run_without_a_team_share_keeps_its_earlier_identity(tiny_scenario):
    from policy.train.ppo import PPOTrainer

    plain = PPOTrainer(tiny_scenario, PPOConfig(n_envs=2, n_steps=4), seed=0).identity()
    assert "team_reward" not in plain["config"]
    shared = PPOTrainer(tiny_scenario, PPOConfig(n_envs=2, n_steps=4, team_reward=0.5), seed=0).identity()
    assert shared["config"]["team_reward"] == 0.5
