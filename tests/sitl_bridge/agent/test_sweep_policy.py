"""``--policy lawnmower`` in the agent: the baseline's lanes from the observation alone."""

from __future__ import annotations

import numpy as np
import pytest

from sim.actions import action_set_for
from sim.geo import world_to_ned_m
from sim.observation import observation_layout
from sim.scenario import load_scenario
from sitl_bridge.agent.decision import DecisionInputs, DecisionMaker
from sitl_bridge.agent.safety import ObstacleEstimate
from sitl_bridge.agent.sweep_policy import LaneSweepPolicy, is_sweep_policy, tracked_obstacles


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


def _observation(scenario, pos: np.ndarray, last_move: np.ndarray, obstacle: np.ndarray, radius: float) -> np.ndarray:
    """The agent's observation (its DecisionMaker) at ``pos`` (world units) with one tracked
    static obstacle at ``obstacle`` (world units, ``radius``)."""
    mpu, step_s = scenario.space.meters_per_unit, scenario.space.step_s
    maker = DecisionMaker(scenario, LaneSweepPolicy(scenario, 0), 0)
    track = ObstacleEstimate(world_to_ned_m(obstacle, mpu), np.zeros(3), radius * mpu)
    return maker.observation(DecisionInputs(
        pos_ned_m=world_to_ned_m(pos, mpu), vel_ned_m_s=world_to_ned_m(last_move, mpu) / step_s, obstacles=[track],
        peers=[], visits=np.zeros(scenario.space.grid_shape, np.int64), found_targets=0, step=0))


def test_tracked_obstacles_are_read_back_from_the_observation() -> None:
    scenario = load_scenario("large")
    pos, obstacle = np.array([10.0, 12.0, 3.0]), np.array([11.0, 13.5, 2.5])
    rel, vel, radius = tracked_obstacles(_observation(scenario, pos, np.zeros(3), obstacle, 0.8), scenario)
    assert np.allclose(rel, [obstacle - pos], atol=1e-4) and np.allclose(vel, 0.0) and np.allclose(radius, [0.8])
    far = _observation(scenario, pos, np.zeros(3), pos + np.array([0.0, 9.0, 0.0]), 0.8)  # beyond the radar
    assert tracked_obstacles(far, scenario)[0].shape == (0, 3)


def test_the_lanes_go_around_an_obstacle_in_the_way_with_the_baselines_detour() -> None:
    """UAV 0 of ``large`` flies its first lane north; an obstacle sits on it: the UAV keeps the
    steering's clearance (avoid_distance + margin, one step ahead) and still reaches the far end."""
    scenario = load_scenario("large")
    actions = action_set_for(scenario.uav.action_set)
    policy = LaneSweepPolicy(scenario, 0)
    lane = policy.waypoints[np.argmax(policy.waypoints[:, 1])]  # the far end of its first lane
    obstacle, radius = np.array([lane[0], 15.0, lane[2]]), 1.0
    pos, move = np.asarray(scenario.uav.starts[0], float), np.zeros(3)
    clearance, ys = [], []
    for _ in range(400):
        act = policy.act(_observation(scenario, pos, move, obstacle, radius))
        move = actions.displacement(np.asarray(act)[None], scenario.uav.speed)[0]
        pos = pos + move
        clearance.append(float(np.linalg.norm(pos - obstacle)) - radius)
        ys.append(pos[1])
    assert min(clearance) > scenario.uav.avoid_distance, min(clearance)
    assert max(ys) > lane[1] - 1.0  # past the obstacle, to the lane's far end
