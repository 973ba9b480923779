"""``--policy lawnmower`` in the agent: the baseline's lanes from the observation alone."""

from __future__ import annotations

import numpy as np
import pytest

from sim.actions import action_set_for
from sim.observation import observation_layout
from sim.scenario import load_scenario
from sitl_bridge.agent.sweep_policy import LaneSweepPolicy, is_sweep_policy


@pytest.mark.parametrize("uav", [0, 13, 31])
def test_each_uav_flies_its_own_strip_to_the_far_edge_and_back(uav: int) -> None:
    scenario = load_scenario("swarm32")
    actions = action_set_for(scenario.uav.action_set)
    policy = LaneSweepPolicy(scenario, uav)
    size = np.asarray(scenario.space.size)
    own = observation_layout(scenario).slice("own_pos")
    pos = np.asarray(scenario.uav.starts[uav], float)
    obs = np.zeros(observation_layout(scenario).dim, np.float32)
    ys, xs = [], []
    for _ in range(1000):
        obs[own] = pos / size * 2.0 - 1.0
        pos = pos + actions.displacement(np.asarray(policy.act(obs))[None], scenario.uav.speed)[0]
        ys.append(pos[1])
        xs.append(pos[0])
    lane_x = policy.waypoints[:, 0]
    assert np.all((np.asarray(xs) > lane_x.min() - 0.3) & (np.asarray(xs) < lane_x.max() + 0.3))  # its strip only
    assert max(ys) > size[1] - 3.0  # reached the far edge
    assert ys[-1] < max(ys) - 10.0  # and loops back


def test_the_position_is_read_back_from_the_observation() -> None:
    scenario = load_scenario("paper-random")
    policy = LaneSweepPolicy(scenario, 1)
    obs = np.zeros(observation_layout(scenario).dim, np.float32)
    want = np.array([3.5, 7.25, 1.5])
    obs[observation_layout(scenario).slice("own_pos")] = want / np.asarray(scenario.space.size) * 2.0 - 1.0
    assert np.allclose(policy.position(obs), want, atol=1e-5)


def test_only_the_lawnmower_name_is_a_sweep_policy() -> None:
    assert is_sweep_policy("lawnmower")
    assert not is_sweep_policy("large") and not is_sweep_policy(None)
