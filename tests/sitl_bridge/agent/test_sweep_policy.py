"""``--policy lawnmower`` in the agent: the baseline's lanes from the observation alone."""

from __future__ import annotations

import numpy as np
import pytest

from sim.actions import action_set_for
from sim.geo import ned_m_to_world, world_to_ned_m
from sim.observation import observation_layout
from sim.scenario import load_scenario
from sim.vehicle import MulticopterBatch, MulticopterLimits
from sitl_bridge.agent.decision import DecisionInputs, DecisionMaker, safety_config_for
from sitl_bridge.agent.safety import ObstacleEstimate, PeerEstimate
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


def _fly_on_the_vehicle_model(scenario, uav: int, steps: int, obstacles: list) -> tuple[LaneSweepPolicy, np.ndarray]:
    """UAV ``uav``'s lawnmower through the agent's decision path (safety layer included) on the
    server's vehicle model (velocity lag, acceleration limits, vertical speed cap), ``steps``
    decisions of 0.5 s at 100 Hz; returns the policy and the track (steps, 3) world units."""
    mpu = scenario.space.meters_per_unit
    policy = LaneSweepPolicy(scenario, uav)
    maker = DecisionMaker(scenario, policy, uav)
    vehicle = MulticopterBatch(world_to_ned_m(np.asarray(scenario.uav.starts[uav], float), mpu)[None])
    vehicle.on_ground[:] = False
    limits, visits = MulticopterLimits(), np.zeros(scenario.space.grid_shape, np.int64)
    track = []
    for k in range(steps):
        decision = maker.decide(DecisionInputs(vehicle.pos_ned_m[0].copy(), vehicle.vel_ned_m_s[0].copy(), obstacles,
                                               [], visits, 0, k))
        for _ in range(50):
            vehicle.step(decision.safe_vel_ned_m_s[None], np.zeros(1), np.full(1, np.nan), np.ones(1, bool),
                         limits=limits, dt_s=0.01)
            track.append(ned_m_to_world(vehicle.pos_ned_m[0], mpu))
    return policy, np.asarray(track)[49::50]


@pytest.mark.parametrize("offset_x", [0.0, -0.4, 0.8])
def test_the_lanes_go_around_an_obstacle_in_the_way_with_the_baselines_detour(offset_x: float) -> None:
    """UAV 0 of ``large`` flies its first lane north on the vehicle model; an obstacle sits on
    or beside the lane: the UAV keeps clear of it (the reflex alone let it fly in) and does not
    stay stuck behind it: it reaches the lane's far end or gives that waypoint up and flies on."""
    scenario = load_scenario("large")
    mpu = scenario.space.meters_per_unit
    lane = LaneSweepPolicy(scenario, 0).waypoints[3]  # the far end of its first north-south lane
    obstacle, radius = np.array([lane[0] + offset_x, 15.0, lane[2]]), 1.0
    estimate = ObstacleEstimate(world_to_ned_m(obstacle, mpu), np.zeros(3), radius * mpu)
    policy, track = _fly_on_the_vehicle_model(scenario, 0, 260, [estimate])
    clearance = np.linalg.norm(track - obstacle, axis=1) - radius
    assert clearance.min() > scenario.uav.avoid_distance / 2, clearance.min()  # 1 m of air at the closest
    assert track[:, 1].max() > lane[1] - 1.0 or policy.index > 3, (track[:, 1].max(), policy.index)


@pytest.mark.parametrize("uav", [1, 4])
def test_the_lanes_are_held_on_the_servers_multicopter_dynamics(uav: int) -> None:
    """On the server's vehicle model the lawnmower keeps most of its cruise speed and its lane: no
    swinging across it (a cross-track correction overshooting the half-step tolerance, which cost
    nine tenths of the speed when the legs were followed from the position, not the resting point)."""
    scenario = load_scenario("attrition")
    policy, track = _fly_on_the_vehicle_model(scenario, uav, 400, [])
    path = np.linalg.norm(np.diff(track, axis=0), axis=1).sum()
    assert path > 0.85 * 400 * scenario.uav.speed, path
    lane_x, lane_z = policy.waypoints[3, 0], policy.waypoints[3, 2]  # the first north-south lane
    on_lane = track[(track[:, 1] > 5.0) & (track[:, 1] < 35.0) & (np.abs(track[:, 2] - lane_z) < 0.5)]
    assert len(on_lane) > 50 and np.abs(on_lane[:, 0] - lane_x).max() < 0.3


def test_two_deployed_sweeps_flying_at_each_other_pass_on_the_vehicle_model() -> None:
    """Two agents' lanes lead them at each other along one line (a transit of the lane handover,
    or two sweeps' lane ends): each steers round the peer its observation shows, on the right,
    through the decision path and the safety layer, on the server's vehicle model; they pass
    each other and keep their separation (before, the safety layer's reversals alone kept them
    facing each other until they collided)."""
    scenario = load_scenario("attrition")
    mpu, step_s = scenario.space.meters_per_unit, scenario.space.step_s
    starts = np.array([[16.0, 39.4, 3.0], [24.0, 39.4, 3.0]])
    limits = MulticopterLimits()  # the agents' braking model at the vehicles' acceleration, as deployed
    safety = safety_config_for(scenario, brake_accel_m_s2=float(np.asarray(limits.accel_xy_m_s2)))
    policies, makers = [], []
    for uav, goal in ((4, starts[1] + [4.0, 0.0, 0.0]), (5, starts[0] - [4.0, 0.0, 0.0])):
        policy = LaneSweepPolicy(scenario, uav, pattern="pooled")
        policy.waypoints, policy.wrap_to, policy.index = np.array([goal]), 0, 0
        policy.origin = starts[len(policies)].copy()
        policies.append(policy)
        makers.append(DecisionMaker(scenario, policy, uav, safety=safety))
    vehicles = MulticopterBatch(world_to_ned_m(starts, mpu))
    vehicles.on_ground[:] = False
    visits = np.zeros(scenario.space.grid_shape, np.int64)
    gaps, xs = [], []
    for k in range(120):
        commands = []
        for me, maker in enumerate(makers):
            peer = PeerEstimate(vehicles.pos_ned_m[1 - me].copy(), vehicles.vel_ned_m_s[1 - me].copy())
            decision = maker.decide(DecisionInputs(vehicles.pos_ned_m[me].copy(), vehicles.vel_ned_m_s[me].copy(), [],
                                                   [peer], visits, 0, k))
            commands.append(decision.safe_vel_ned_m_s)
        for _ in range(int(step_s * 100)):
            vehicles.step(np.array(commands), np.zeros(2), np.full(2, np.nan), np.ones(2, bool), limits=limits,
                          dt_s=0.01)
            gaps.append(float(np.linalg.norm(vehicles.pos_ned_m[0] - vehicles.pos_ned_m[1])) / mpu)
        xs.append(ned_m_to_world(vehicles.pos_ned_m, mpu)[:, 0])
    assert min(gaps) > scenario.uav.separation, min(gaps)
    assert xs[-1][0] > xs[-1][1] + 2.0, xs[-1]  # they passed each other
