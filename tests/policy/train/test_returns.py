import numpy as np
import pytest

from policy.train.returns import discounted_return, gae, reward_to_go


def test_discounted_return_matches_eq6_by_hand():
    rewards = np.array([1.0, -2.0, 10.0])
    # J = 1 + 0.9 * -2 + 0.81 * 10
    assert discounted_return(rewards, 0.9) == pytest.approx(1.0 - 1.8 + 8.1)


def test_discounted_return_is_batched_and_masked():
    rewards = np.array([[1.0, 5.0], [1.0, 5.0], [1.0, 99.0]])  # (T=3, batch=2)
    mask = np.array([[True, True], [True, True], [True, False]])  # second ended after 2 steps
    J = discounted_return(rewards, 0.5, mask)
    np.testing.assert_allclose(J, [1 + 0.5 + 0.25, 5 + 2.5])


def test_reward_to_go_stops_at_done_and_bootstraps():
    rewards = np.array([1.0, 2.0, 3.0, 4.0])
    dones = np.array([False, True, False, False])
    g = reward_to_go(rewards, dones, 0.5, last_values=np.array(8.0))
    # after the done: 4 + 0.5*8 = 8, 3 + 0.5*8 = 7; before: 2, 1 + 0.5*2 = 2
    np.testing.assert_allclose(g, [2.0, 2.0, 7.0, 8.0])


def test_gae_by_hand_and_lambda_one_equals_reward_to_go():
    rewards = np.array([1.0, 0.0, 2.0])
    values = np.array([0.5, 1.0, 0.0])
    dones = np.array([False, False, True])
    adv, ret = gae(rewards, values, dones, np.array(5.0), gamma=0.9, lam=0.5)
    d2 = 2.0 - 0.0  # terminal: no bootstrap
    d1 = 0.0 + 0.9 * 0.0 - 1.0
    d0 = 1.0 + 0.9 * 1.0 - 0.5
    a1 = d1 + 0.45 * d2
    a0 = d0 + 0.45 * a1
    np.testing.assert_allclose(adv, [a0, a1, d2])
    np.testing.assert_allclose(ret, adv + values)
    adv1, _ = gae(rewards, values, dones, np.array(5.0), gamma=0.9, lam=1.0)
    np.testing.assert_allclose(adv1, reward_to_go(rewards, dones, 0.9) - values)
