"""The policies shipped in policy/artifacts load, pass every check against their scenario,
and fly it: a short seeded evaluation, in the mode the artifacts README reports them in,
succeeds without collision."""

import numpy as np
import pytest

from policy.evaluate import evaluate
from policy.policy_controller import RuntimeController
from policy.runtime.artifact import load_artifact, resolve_policy_path, shipped_policy_names
from sim.actions import action_set_for
from sim.env import SearchEnv
from sim.scenario import load_scenario

REQUIRED = ("paper", "paper-random")
# The mode each policy's figures are reported in (policy/artifacts/README.md): memoryless
# policies on random layouts find every target more often when they sample.
MODES = {"paper": "greedy", "paper-random": "sampled", "large": "greedy", "large-teams": "greedy",
         "moving-targets": "greedy", "attrition": "greedy", "evasive": "greedy"}
#: The world a policy trained on a mix of team sizes flies at a given size (``large-<N>uav``).
TEAM_WORLDS = {"large-teams": "large"}


def test_required_policies_are_shipped():
    assert set(REQUIRED) <= set(shipped_policy_names())


@pytest.mark.parametrize("name", sorted(MODES))
def test_each_shipped_policy_recommends_the_mode_of_its_figures(name):
    """What ``eval``, ``agent`` and ``swarm`` fly by default is the mode the README reports."""
    assert load_artifact(resolve_policy_path(name)).recommended_mode == MODES[name]


@pytest.mark.parametrize("name", REQUIRED)
def test_shipped_policy_loads_strictly_and_acts(name):
    scenario = load_scenario(name)
    art = load_artifact(resolve_policy_path(name), scenario=scenario, strict_scenario=True,
                        action_set=action_set_for(scenario.uav.action_set))
    assert art.header["training"]["seed"] is not None and art.header["training"]["command"].startswith("swarmsearch")
    assert art.evaluation["episodes"] == 1000
    controller = RuntimeController.from_file(name, scenario, greedy=MODES[name] == "greedy")
    env = SearchEnv(scenario, n_envs=3, seed=0)
    actions = controller.act(env, env.reset())
    assert actions.shape == (3, scenario.n_uav) and actions.dtype == np.int64
    result = evaluate(scenario, lambda: controller, episodes=20, seed=0)
    assert result.summary["success_rate"] >= 0.9
    assert result.summary["collisions_per_episode"] == 0.0


@pytest.mark.parametrize("name", [n for n in shipped_policy_names() if n not in REQUIRED])
def test_every_other_shipped_policy_loads_strictly_and_searches(name):
    """Policies shipped beyond the required ones (``large``) load against their scenario and
    find most targets on a few seeded episodes (a loose bar: their figures are in the artifacts
    README, and a dynamic world may be won rarely by any searcher)."""
    scenario = load_scenario(name)
    load_artifact(resolve_policy_path(name), scenario=scenario, strict_scenario=True,
                  action_set=action_set_for(scenario.uav.action_set))
    controller = RuntimeController.from_file(name, scenario, greedy=MODES.get(name, "greedy") == "greedy")
    result = evaluate(scenario, lambda: controller, episodes=8, seed=0, n_envs=8)
    assert result.summary["mean_targets_found"] >= 0.7 * scenario.n_targets
    assert result.summary["collisions_per_episode"] <= 0.25


def _any_team_size_policies() -> list[str]:
    from policy.runtime.numpy_runtime import PolicyRuntime

    return [n for n in shipped_policy_names() if PolicyRuntime.from_file(n).contract.n_agents is None]


@pytest.mark.parametrize("name", _any_team_size_policies())
@pytest.mark.parametrize("team", [4, 32])
def test_a_policy_for_any_team_size_loads_and_acts_for_4_and_32_uavs(name, team):
    scenario = load_scenario(TEAM_WORLDS.get(name, name), n_uav=team)
    controller = RuntimeController.from_file(name, scenario)
    env = SearchEnv(scenario, n_envs=2, seed=0)
    obs = env.reset()
    controller.reset(env)
    for _ in range(5):
        actions = controller.act(env, obs)
        assert actions.shape == (2, team) and actions.dtype == np.int64
        assert ((actions >= 0) & (actions < env.action_set.n)).all()
        obs = env.step(actions)[0]


@pytest.mark.parametrize("team", [4, 32])
def test_the_team_size_policy_flies_as_its_advisor_at_sizes_it_was_and_was_not_trained_on(team):
    """``large-teams`` (trained on 4-16 UAVs) finds what the lawnmower finds, as fast, on the
    same seeded episodes (policy/artifacts/README.md: identical on 1000 episodes per size)."""
    from policy.baselines.registry import get_baseline

    scenario = load_scenario("large", n_uav=team)
    policy = evaluate(scenario, lambda: RuntimeController.from_file("large-teams", scenario), 8, seed=5, n_envs=8)
    sweep = evaluate(scenario, lambda: get_baseline("lawnmower", scenario), 8, seed=5, n_envs=8)
    for key in ("success", "targets_found", "steps_to_find_all", "collisions"):
        np.testing.assert_array_equal(policy.per_episode[key], sweep.per_episode[key], err_msg=key)
