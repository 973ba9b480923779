"""Advice (policy.advice): a scripted baseline's action as an input of a learned policy, in the
env, the artifact and contract, evaluation, and training."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from policy.advice import ADVICE_PART, AdvisedEnv, advice_features, advice_size, advised_layout
from policy.baselines import get_baseline
from policy.controllers import resolve_controller
from policy.evaluate import evaluate
from policy.runtime.artifact import ArtifactError
from policy.runtime.contract import PolicyContract, PolicyContractError, parse_contract_fields
from policy.runtime.loading import load_deployable_policy
from sim.actions import action_set_for
from sim.env import SearchEnv
from sim.observation import observation_layout
from sim.scenario import load_scenario
from tests.policy.advised_artifacts import save_copying_policy


def test_advice_features_are_a_one_hot_or_a_scaled_velocity():
    one_hot = advice_features(np.array([[0, 4], [2, 1]]), 5, speed=0.3)
    assert one_hot.shape == (2, 2, 5) and one_hot.dtype == np.float32
    np.testing.assert_array_equal(one_hot.argmax(-1), [[0, 4], [2, 1]])
    np.testing.assert_array_equal(one_hot.sum(-1), 1.0)
    velocity = advice_features(np.array([[0.3, -0.15, 0.0]]), None, speed=0.3)
    np.testing.assert_allclose(velocity, [[1.0, -0.5, 0.0]])
    assert advice_size(None) == 3 and advice_size(7) == 7
    with pytest.raises(ValueError, match=r"outside 0\.\.4"):
        advice_features(np.array([5]), 5, speed=0.3)


def test_advised_layout_appends_the_advice_part():
    layout = observation_layout()
    advised = advised_layout(layout, 7)
    assert advised.version == layout.version and advised.dim == layout.dim + 7
    assert advised.slice(ADVICE_PART) == slice(layout.dim, layout.dim + 7)
    assert advised.slice("peers") == layout.slice("peers")


def test_advised_env_appends_the_baselines_actions_for_the_same_step():
    scenario = load_scenario("paper-random")
    advised_env = AdvisedEnv(SearchEnv(scenario, n_envs=4, seed=3), "lawnmower")
    twin = SearchEnv(scenario, n_envs=4, seed=3)
    lawnmower = get_baseline("lawnmower", scenario)
    obs, twin_obs = advised_env.reset(), twin.reset()
    lawnmower.reset(twin)
    rng = np.random.default_rng(0)
    base, n = twin.obs_dim, twin.action_set.n
    assert advised_env.obs_dim == base + n and obs.shape == (4, scenario.n_uav, base + n)
    for _ in range(30):  # random moves: the advice follows the UAVs wherever they go
        expected = lawnmower.act(twin, twin_obs)
        np.testing.assert_array_equal(obs[..., :base], twin_obs)
        np.testing.assert_array_equal(obs[..., base:].argmax(-1), expected)
        actions = rng.integers(0, n, (4, scenario.n_uav))
        obs = advised_env.step(actions)[0]
        twin_obs = twin.step(actions)[0]
    assert advised_env.state is advised_env.env.state  # the rest is the wrapped env's


def test_advised_env_pickles_with_its_advisors_plan():
    scenario = load_scenario("paper-random")
    env = AdvisedEnv(SearchEnv(scenario, n_envs=2, seed=1), "lawnmower")
    env.reset()
    lawnmower = get_baseline("lawnmower", scenario)
    lawnmower.reset(env.env)
    for _ in range(10):
        env.step(np.asarray(env.advice.last_actions))
    copy = pickle.loads(pickle.dumps(env))
    for _ in range(20):
        actions = np.asarray(env.advice.last_actions)
        np.testing.assert_array_equal(env.step(actions)[0], copy.step(actions)[0])


def test_a_policy_that_copies_its_advice_flies_the_advisors_episodes(tmp_path):
    scenario = load_scenario("paper-random")
    path = save_copying_policy(tmp_path / "copy.npz", scenario)
    policy = evaluate(scenario, resolve_controller(str(path), scenario), episodes=48, seed=5).summary
    lawnmower = evaluate(scenario, resolve_controller("lawnmower", scenario), episodes=48, seed=5).summary
    assert lawnmower["success_rate"] > 0.9
    for key in ("success_rate", "mean_steps_to_find_all", "collisions_per_episode", "coverage"):
        assert policy[key] == lawnmower[key], key


def test_the_contract_counts_the_advice_and_round_trips_it(tmp_path):
    scenario = load_scenario("paper-random")
    action_set = action_set_for(scenario.uav.action_set)
    path = save_copying_policy(tmp_path / "copy.npz", scenario)
    contract = load_deployable_policy(str(path), scenario).contract
    base, n = observation_layout(scenario).dim, action_set.n
    assert contract.advisor == "lawnmower" and contract.obs_dim == base + n
    assert PolicyContract.from_metadata(contract.as_metadata()) == contract
    fits = {"layout_version": contract.layout_version, "obs_dim": base, "action_set": action_set.name,
            "n_actions": n, "n_uav": scenario.n_uav}
    unadvised = PolicyContract.from_metadata({**contract.as_metadata(), "swarmsearch.advisor": ""})
    with pytest.raises(PolicyContractError, match=f"expects observations of {base + n} values, the scenario "
                                                  f"gives {base}$"):
        unadvised.check_against(**fits)
    short = PolicyContract(layout_version=contract.layout_version, obs_dim=base, action_set=action_set.name,
                           n_actions=n, advisor="lawnmower")
    with pytest.raises(PolicyContractError, match=rf"gives {base} \+ {n} of lawnmower's advice"):
        short.check_against(**fits)


def test_bad_advisors_are_refused_by_name(tmp_path):
    assert parse_contract_fields(["advisor=lawnmower"]) == {"swarmsearch.advisor": "lawnmower"}
    assert parse_contract_fields(["advisor=none"]) == {"swarmsearch.advisor": ""}
    with pytest.raises(PolicyContractError, match="advisor must be none or one of lawnmower"):
        parse_contract_fields(["advisor=random"])
    with pytest.raises(PolicyContractError, match="advisor must be one of"):
        PolicyContract(layout_version=3, obs_dim=110, action_set="paper5", n_actions=5, advisor="oracle")
    with pytest.raises(ArtifactError, match="advisor 'oracle'"):
        save_copying_policy(tmp_path / "bad.npz", load_scenario("paper-random"), advisor="oracle")
