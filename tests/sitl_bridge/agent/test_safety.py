"""The agent's safety layer and decision step (pure, no sockets)."""

from __future__ import annotations

import numpy as np
import pytest

from sim.env import SearchEnv
from sim.geo import world_to_ned_m
from sitl_bridge.agent.decision import DecisionInputs, DecisionMaker, safety_config_for
from sitl_bridge.agent.safety import ObstacleEstimate, PeerEstimate, SafetyConfig, apply_safety
from tests.conftest import scenario_with

CFG = SafetyConfig(max_speed_m_s=4.0, avoid_distance_m=2.0, separation_m=3.0,
                   fence_min_ned=(0.0, 0.0, -30.0), fence_max_ned=(140.0, 140.0, 0.0),
                   fence_margin_m=1.0, horizon_s=0.5)
HERE = np.array([50.0, 50.0, -20.0])


def test_speed_limit_clips_norm() -> None:
    res = apply_safety(HERE, np.array([10.0, 0.0, 0.0]), [], [], CFG)
    assert np.allclose(res.vel_ned_m_s, [4.0, 0.0, 0.0]) and res.fired == ["speed_limit"]


def test_reflex_reverses_toward_a_moving_obstacle() -> None:
    # Obstacle 6.5 m north, radius 5, closing at 1 m/s: after 0.5 s at 4 m/s north the
    # clearance would be 6.5 - 0.5 - 2 - 5 = -1 < 2 m -> reverse.
    obstacle = ObstacleEstimate(HERE + np.array([6.5, 0, 0]), np.array([-1.0, 0, 0]), 5.0)
    res = apply_safety(HERE, np.array([4.0, 0.0, 0.0]), [obstacle], [], CFG)
    assert np.allclose(res.vel_ned_m_s, [-4.0, 0.0, 0.0]) and "obstacle_reflex" in res.fired
    # The same obstacle moving away fast is no threat.
    leaving = ObstacleEstimate(HERE + np.array([6.5, 0, 0]), np.array([8.0, 0, 0]), 5.0)
    assert apply_safety(HERE, np.array([4.0, 0.0, 0.0]), [leaving], [], CFG).fired == []


def test_peer_reflex_reverses_a_move_toward_a_peer_like_the_sim() -> None:
    cfg = SafetyConfig(**{**CFG.__dict__, "peer_reflex_m": 4.0, "separation_m": 0.5})
    peer = PeerEstimate(HERE + np.array([5.0, 0, 0]), np.array([-2.0, 0, 0]))  # 4 m away after 0.5 s
    res = apply_safety(HERE, np.array([4.0, 0.0, 0.0]), [], [peer], cfg)
    assert np.allclose(res.vel_ned_m_s, [-4.0, 0.0, 0.0]) and res.fired == ["peer_reflex"]
    # Moving away from the same peer is left alone; so is everything when the rule is off.
    assert apply_safety(HERE, np.array([-4.0, 0.0, 0.0]), [], [peer], cfg).fired == []
    assert "peer_reflex" not in apply_safety(HERE, np.array([4.0, 0.0, 0.0]), [], [peer], CFG).fired


def test_safety_config_follows_the_scenario_peer_reflex() -> None:
    on = safety_config_for(scenario_with("paper", uav={"peer_reflex": True}))
    off = safety_config_for(scenario_with("paper", uav={"peer_reflex": False}))
    assert off.peer_reflex_m is None and on.peer_reflex_m == (0.2 + 0.2) * 10.0


def test_trapped_between_obstacles_escapes_away_from_nearest() -> None:
    ahead = ObstacleEstimate(HERE + np.array([6.0, 0, 0]), np.zeros(3), 5.0)
    behind = ObstacleEstimate(HERE + np.array([-6.5, 0, 0]), np.zeros(3), 5.0)
    res = apply_safety(HERE, np.array([4.0, 0.0, 0.0]), [ahead, behind], [], CFG)
    assert "obstacle_escape" in res.fired
    assert res.vel_ned_m_s[0] < 0 and np.isclose(np.linalg.norm(res.vel_ned_m_s), 4.0)


def test_peer_separation_removes_closing_component() -> None:
    peer = PeerEstimate(HERE + np.array([3.0, 0, 0]), np.zeros(3))
    res = apply_safety(HERE, np.array([3.0, 2.0, 0.0]), [], [peer], CFG)
    assert np.allclose(res.vel_ned_m_s, [0.0, 2.0, 0.0]) and res.fired == ["peer_separation"]


def test_geofence_zeroes_components_that_leave() -> None:
    edge = np.array([138.5, 50.0, -20.0])
    res = apply_safety(edge, np.array([3.0, 1.0, 0.0]), [], [], CFG)
    assert np.allclose(res.vel_ned_m_s, [0.0, 1.0, 0.0]) and res.fired == ["geofence"]
    res = apply_safety(edge, np.array([-4.0, 0.0, 0.0]), [], [], CFG)
    assert res.fired == [], "flying back inside is allowed"
    res = apply_safety(HERE, np.array([np.nan, 0.0, 0.0]), [], [], CFG)
    assert np.allclose(res.vel_ned_m_s, 0.0)


class _Constant:
    def __init__(self, action: int) -> None:
        self.action = action

    def act(self, obs, greedy=True, rng=None, agent_index=None):
        return np.int64(self.action)


def test_agent_observation_equals_training_observation() -> None:
    """The deployed agent builds, from NED inputs, exactly the observation the env gives."""
    scenario = scenario_with("paper", sensing={"position_noise_sigma": 0.0, "velocity_noise_sigma": 0.0,
                                               "obstacle_detection_prob": 1.0})
    env = SearchEnv(scenario, n_envs=1, seed=3)
    env.reset()
    for _ in range(20):
        env_obs, *_ = env.step(np.zeros((1, 4), np.int64))
    mpu, step_s = scenario.space.meters_per_unit, scenario.space.step_s
    st = env.state
    for uav in range(4):
        own = st.uav_pos[0, uav]
        clearance = np.linalg.norm(st.obstacle_pos[0] - own, axis=1) - st.obstacle_radius[0]
        in_range = clearance <= scenario.uav.radar_range
        obstacles = [ObstacleEstimate(world_to_ned_m(st.obstacle_pos[0, k], mpu),
                                      world_to_ned_m(st.obstacle_vel[0, k], mpu) / step_s,
                                      st.obstacle_radius[0, k] * mpu) for k in np.flatnonzero(in_range)]
        peers = [PeerEstimate(world_to_ned_m(st.uav_pos[0, j], mpu), np.zeros(3)) for j in range(4) if j != uav]
        inp = DecisionInputs(pos_ned_m=world_to_ned_m(own, mpu),
                             vel_ned_m_s=world_to_ned_m(st.uav_vel[0, uav], mpu) / step_s,
                             obstacles=obstacles, peers=peers, visits=st.visits[0],
                             found_targets=int(st.target_found[0].sum()), step=int(st.step[0]))
        maker = DecisionMaker(scenario, _Constant(0), uav)
        assert np.allclose(maker.observation(inp), env_obs[0, uav], atol=1e-5)


def test_decision_turns_action_into_ned_velocity() -> None:
    scenario = scenario_with("paper")
    maker = DecisionMaker(scenario, _Constant(1), 0, safety_config_for(scenario))  # paper5 a2 = +X = east
    inp = DecisionInputs(pos_ned_m=np.array([50.0, 50.0, -20.0]), vel_ned_m_s=np.zeros(3), obstacles=[],
                         peers=[], visits=np.zeros(scenario.space.grid_shape, np.int32), found_targets=0, step=0)
    decision = maker.decide(inp)
    assert np.allclose(decision.safe_vel_ned_m_s, [0.0, scenario.speed_m_s, 0.0])


def test_sampled_decisions_repeat_per_seed_and_uav_and_differ_between_uavs() -> None:
    from policy.runtime.numpy_runtime import PolicyRuntime

    scenario = scenario_with("paper-random")
    policy = PolicyRuntime.from_file("paper-random")
    inp = DecisionInputs(pos_ned_m=np.array([50.0, 50.0, -20.0]), vel_ned_m_s=np.zeros(3), obstacles=[],
                         peers=[], visits=np.zeros(scenario.space.grid_shape, np.int32), found_targets=0, step=0)

    def draws(uav: int, seed: int) -> list[int]:
        maker = DecisionMaker(scenario, policy, uav, greedy=False, seed=seed)
        return [int(maker.decide(inp).action) for _ in range(60)]

    assert draws(1, seed=7) == draws(1, seed=7)
    assert draws(1, seed=7) != draws(1, seed=8)
    # Agents of one swarm share the seed, not their random streams.
    first = DecisionMaker(scenario, policy, 1, greedy=False, seed=7).rng.random(8)
    second = DecisionMaker(scenario, policy, 2, greedy=False, seed=7).rng.random(8)
    assert not np.allclose(first, second)


@pytest.mark.parametrize("brake_accel_m_s2", [None, 3.0])
def test_the_peer_rules_give_the_same_command_with_and_without_their_reach_filter(monkeypatch,
                                                                                   brake_accel_m_s2) -> None:
    """``_peers_within_reach`` only skips peers the peer rules cannot act on: random crowds of
    peers near and far, every rule run on all of them instead, give the very same result (the
    world's one-step rule, and the braking model's paths from the vehicle's velocity)."""
    from sitl_bridge.agent import safety

    cfg = SafetyConfig(max_speed_m_s=4.0, avoid_distance_m=2.0, separation_m=3.0, fence_min_ned=(-500.0, -500.0, -60.0),
                       fence_max_ned=(500.0, 500.0, 0.0), horizon_s=0.5, peer_reflex_m=4.0,
                       brake_accel_m_s2=brake_accel_m_s2)
    rng = np.random.default_rng(7)
    cases = []
    for _ in range(400):
        pos = rng.uniform(-20.0, 20.0, 3)
        vel = rng.normal(0.0, 3.0, 3)
        peers = [PeerEstimate(pos + rng.normal(0.0, rng.choice([1.5, 4.0, 30.0]), 3), rng.normal(0.0, 2.0, 3))
                 for _ in range(int(rng.integers(0, 32)))]
        cases.append((pos, vel, peers, rng.normal(0.0, 2.5, 3)))
    filtered = [apply_safety(pos, vel, [], peers, cfg, vehicle) for pos, vel, peers, vehicle in cases]
    monkeypatch.setattr(safety, "_peers_within_reach", lambda pos, vel, peers, *_: peers)
    everyone = [apply_safety(pos, vel, [], peers, cfg, vehicle) for pos, vel, peers, vehicle in cases]
    fired = sum(bool(r.fired) for r in everyone)
    assert fired > 40  # the crowds do make the peer rules fire
    for a, b in zip(filtered, everyone, strict=True):
        assert a.fired == b.fired
        assert np.array_equal(a.vel_ned_m_s, b.vel_ned_m_s)
