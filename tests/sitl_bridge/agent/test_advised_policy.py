"""A learned policy with an advisor in the agent (sitl_bridge.agent.advised_policy): the advisor
is the baseline this UAV flies on its own, stepped once per decision, with its team hooks."""

from __future__ import annotations

import numpy as np
import pytest

from policy.runtime.contract import PolicyContractError
from sim.geo import ned_m_to_world, world_to_ned_m
from sim.scenario import load_scenario
from sitl_bridge.agent.advised_policy import AdvisedPolicy, load_agent_policy
from sitl_bridge.agent.baseline_policy import TeamBaselinePolicy, make_agent_baseline
from sitl_bridge.agent.decision import DecisionInputs, DecisionMaker
from sitl_bridge.agent.sweep_policy import LaneSweepPolicy, TeamAwarePolicy
from sitl_bridge.agent.team import HeardPeers
from tests.policy.advised_artifacts import save_copying_policy

SCENARIO = load_scenario("moving-targets")  # 8 UAVs, axis6+hover
MPU = SCENARIO.space.meters_per_unit
OWN = 1


def _inputs(pos_world: np.ndarray, step: int) -> DecisionInputs:
    return DecisionInputs(pos_ned_m=world_to_ned_m(pos_world, MPU), vel_ned_m_s=np.zeros(3), obstacles=[], peers=[],
                          visits=np.zeros(SCENARIO.space.grid_shape, np.int64), found_targets=0, step=step,
                          heard=HeardPeers(pos_ned_m={}, vel_ned_m_s={}, swept=frozenset()))


def _fly_both(advised: DecisionMaker, alone: DecisionMaker, decisions: int) -> list[int]:
    """Both makers from the same inputs, flying the advised one's safe velocity; its actions."""
    pos = np.asarray(SCENARIO.uav.starts[OWN], float)
    actions = []
    for step in range(decisions):
        inp = _inputs(pos, step)
        mine, theirs = advised.decide(inp), alone.decide(inp)
        assert mine.refusal is None and theirs.refusal is None
        assert int(mine.action) == int(theirs.action), step
        actions.append(int(mine.action))
        pos = pos + ned_m_to_world(mine.safe_vel_ned_m_s, MPU) * SCENARIO.space.step_s
    return actions


def test_a_policy_that_copies_its_lawnmower_advice_flies_the_lawnmowers_decisions(tmp_path) -> None:
    path = save_copying_policy(tmp_path / "copy.npz", SCENARIO, advisor="lawnmower")
    policy = load_agent_policy(str(path), SCENARIO, OWN)
    assert isinstance(policy, AdvisedPolicy) and isinstance(policy.advisor, LaneSweepPolicy)
    assert isinstance(policy, TeamAwarePolicy)  # the runner tells it of losses, for the lanes
    actions = _fly_both(DecisionMaker(SCENARIO, policy, OWN), DecisionMaker(SCENARIO, LaneSweepPolicy(SCENARIO, OWN),
                                                                            OWN), 60)
    assert len(set(actions)) >= 2  # it turned: the advice is not a constant


def test_a_team_advisor_gets_the_team_picture_before_each_decision(tmp_path) -> None:
    path = save_copying_policy(tmp_path / "copy.npz", SCENARIO, advisor="greedy-frontier")
    policy = load_agent_policy(str(path), SCENARIO, OWN)
    assert isinstance(policy, AdvisedPolicy) and isinstance(policy.advisor, TeamBaselinePolicy)
    alone = make_agent_baseline("greedy-frontier", SCENARIO, OWN)
    _fly_both(DecisionMaker(SCENARIO, policy, OWN), DecisionMaker(SCENARIO, alone, OWN), 10)


def test_a_loss_changes_the_advisors_lanes(tmp_path) -> None:
    policy = load_agent_policy(str(save_copying_policy(tmp_path / "copy.npz", SCENARIO)), SCENARIO, OWN)
    alone = LaneSweepPolicy(SCENARIO, OWN)
    members = np.ones(SCENARIO.n_uav, bool)
    members[0] = False
    positions = np.asarray(SCENARIO.uav.starts, float)
    before = policy.advisor.waypoints.copy()
    policy.plan_over(members, positions, 0)
    alone.plan_over(members, positions, 0)
    np.testing.assert_array_equal(policy.advisor.waypoints, alone.waypoints)
    assert policy.advisor.waypoints.shape != before.shape or not np.array_equal(policy.advisor.waypoints, before)


def test_a_baseline_name_is_flown_as_the_baseline_and_takes_no_policy_meta() -> None:
    assert isinstance(load_agent_policy("lawnmower", SCENARIO, OWN), LaneSweepPolicy)
    with pytest.raises(ValueError, match=r"--policy-meta applies to \.onnx models only"):
        load_agent_policy("lawnmower", SCENARIO, OWN, {"swarmsearch.obs_dim": "105"})


def test_an_advised_policy_for_another_action_set_is_refused_before_flight(tmp_path) -> None:
    path = save_copying_policy(tmp_path / "copy.npz", load_scenario("paper"))  # paper5: 5 actions
    with pytest.raises((PolicyContractError, ValueError), match=r"action set|actions|observations"):
        load_agent_policy(str(path), SCENARIO, OWN)
