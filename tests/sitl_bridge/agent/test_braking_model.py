"""The safety layer's braking model: a vehicle that cannot turn on the spot stays clear.

Closed loop against the simulator's own vehicle model (:class:`sim.vehicle.MulticopterBatch`,
the dynamics the simulated autopilots fly): a policy that keeps asking to fly into an obstacle,
the safety layer between it and the vehicle every decision, the vehicle's horizontal
acceleration limited as PX4's ``MPC_ACC_HOR`` limits it.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from sim.vehicle import MulticopterBatch, MulticopterLimits
from sitl_bridge.agent.config import AgentOptions
from sitl_bridge.agent.safety import ObstacleEstimate, PeerEstimate, SafetyConfig, apply_safety, reach_path
from sitl_bridge.sitl.personalities import horizontal_accel_m_s2

INSTANT = SafetyConfig(max_speed_m_s=4.0, avoid_distance_m=2.0, separation_m=3.0,
                       fence_min_ned=(-500.0, -500.0, -60.0), fence_max_ned=(500.0, 500.0, 0.0),
                       fence_margin_m=1.0, horizon_s=0.5)
NORTH = np.array([4.0, 0.0, 0.0])
SUBSTEPS = 10


def _closest_approach_m(cfg: SafetyConfig, obstacle_north_m: float, obstacle_east_m: float,
                        vehicle_accel_m_s2: float) -> float:
    """Fly north at 4 m/s toward a 5 m obstacle for 30 s, the policy always asking north:
    the least distance (m) the vehicle came to the obstacle's surface."""
    obstacle = ObstacleEstimate(np.array([obstacle_north_m, obstacle_east_m, -20.0]), np.zeros(3), 5.0)
    vehicle = MulticopterBatch(np.array([[0.0, 0.0, -20.0]]))
    vehicle.vel_ned_m_s[:] = NORTH
    limits = MulticopterLimits(accel_xy_m_s2=vehicle_accel_m_s2)
    closest = np.inf
    for _ in range(60):
        safe = apply_safety(vehicle.pos_ned_m[0], NORTH, [obstacle], [], cfg, vehicle.vel_ned_m_s[0].copy())
        for _ in range(SUBSTEPS):
            vehicle.step(safe.vel_ned_m_s[None], np.array([np.nan]), np.zeros(1), np.array([True]),
                         limits=limits, dt_s=cfg.horizon_s / SUBSTEPS)
            closest = min(closest, float(np.linalg.norm(vehicle.pos_ned_m[0] - obstacle.pos_ned_m)) - 5.0)
    return closest


# every phase of the decision grid against the obstacle (2 m of travel per decision), head-on and
# off-centre
GEOMETRIES = [(40.0 + k * 0.1, east) for k in range(21) for east in (0.0, 3.0)]


def test_the_world_rule_alone_flies_an_accelerating_vehicle_into_an_obstacle() -> None:
    """The reason for the model: the world's turn-on-the-spot rule lets the vehicle hit."""
    closest = min(_closest_approach_m(INSTANT, north, east, 3.0) for north, east in GEOMETRIES)
    assert closest < 0.0


@pytest.mark.parametrize("vehicle_accel_m_s2", [2.5, 3.0])
def test_with_the_vehicle_acceleration_the_vehicle_keeps_the_avoid_distance(vehicle_accel_m_s2: float) -> None:
    cfg = dataclasses.replace(INSTANT, brake_accel_m_s2=vehicle_accel_m_s2)
    closest = min(_closest_approach_m(cfg, north, east, vehicle_accel_m_s2) for north, east in GEOMETRIES)
    assert closest >= cfg.avoid_distance_m - 0.05  # the path's sampling, 0.125 m at most between points


def test_a_mismatched_acceleration_still_never_touches() -> None:
    """The agent's default (2.5) flying a PX4 vehicle (3) and the reverse: clear of the surface."""
    for assumed, actual in ((2.5, 3.0), (3.0, 2.5)):
        cfg = dataclasses.replace(INSTANT, brake_accel_m_s2=assumed)
        assert min(_closest_approach_m(cfg, north, east, actual) for north, east in GEOMETRIES) > 1.0


def _closest_to_a_closing_obstacle_m(cfg: SafetyConfig, start_north_m: float, track_share: float) -> float:
    """The soak's collision (2026-12-18) in closed loop: the UAV flies south at 4 m/s, a 9.7 m
    obstacle 3.2 m east and 1.2 m above its line comes north at 1.9 m/s, closing in east and down
    too, and its track says only ``track_share`` of that velocity (a track lags a turning
    obstacle): the least distance (m) to its surface over 20 s."""
    true_vel = np.array([1.9, -0.5, 0.5])
    centre = np.array([-30.0 - start_north_m, 3.2, -31.6])
    vehicle = MulticopterBatch(np.array([[0.0, 0.0, -30.4]]))
    vehicle.vel_ned_m_s[:] = -NORTH
    limits = MulticopterLimits(accel_xy_m_s2=3.0)
    closest = np.inf
    for _ in range(40):
        track = ObstacleEstimate(centre.copy(), true_vel * track_share, 9.71)
        safe = apply_safety(vehicle.pos_ned_m[0], -NORTH, [track], [], cfg, vehicle.vel_ned_m_s[0].copy())
        for _ in range(SUBSTEPS):
            vehicle.step(safe.vel_ned_m_s[None], np.array([np.nan]), np.zeros(1), np.array([True]),
                         limits=limits, dt_s=cfg.horizon_s / SUBSTEPS)
            centre = centre + true_vel * cfg.horizon_s / SUBSTEPS
            closest = min(closest, float(np.linalg.norm(vehicle.pos_ned_m[0] - centre)) - 9.71)
    return closest


def test_a_moving_obstacle_grows_by_the_speed_margin_so_a_lagging_track_does_not_catch_the_uav() -> None:
    braking = dataclasses.replace(INSTANT, brake_accel_m_s2=3.0)
    starts = [k * 0.1 for k in range(21)]
    no_margin = dataclasses.replace(braking, obstacle_speed_margin_m_s=0.0)
    assert min(_closest_to_a_closing_obstacle_m(no_margin, s, 0.3) for s in starts) < 0.0  # caught
    assert min(_closest_to_a_closing_obstacle_m(braking, s, 0.3) for s in starts) > 0.5  # the default, 1 m/s
    assert min(_closest_to_a_closing_obstacle_m(braking, s, 1.0) for s in starts) >= braking.avoid_distance_m
    with pytest.raises(ValueError, match="obstacle_speed_margin_m_s"):
        dataclasses.replace(braking, obstacle_speed_margin_m_s=-1.0)


def _closest_head_on_m(cfg: SafetyConfig, gap_m: float, offset_east_m: float, accel_m_s2: float) -> float:
    """Two UAVs in one lane fly at each other at 4 m/s each for 20 s, both policies always asking
    to go on, both agents' safety layers seeing the other's true state at each decision (taken at
    the same instant, the worst case): the least distance (m) between them."""
    start = np.array([[0.0, 0.0, -20.0], [gap_m, offset_east_m, -20.0]])
    vehicles = MulticopterBatch(start)
    asked = np.array([NORTH, -NORTH])
    vehicles.vel_ned_m_s[:] = asked
    limits = MulticopterLimits(accel_xy_m_s2=np.full(2, accel_m_s2))
    peer_cfg = dataclasses.replace(cfg, peer_reflex_m=4.0)
    closest = np.inf
    for _ in range(40):
        pos, vel = vehicles.pos_ned_m.copy(), vehicles.vel_ned_m_s.copy()
        safe = np.array([apply_safety(pos[i], asked[i], [], [PeerEstimate(pos[1 - i], vel[1 - i])], peer_cfg,
                                      vel[i]).vel_ned_m_s for i in range(2)])
        for _ in range(SUBSTEPS):
            vehicles.step(safe, np.full(2, np.nan), np.zeros(2), np.ones(2, bool), limits=limits,
                          dt_s=cfg.horizon_s / SUBSTEPS)
            closest = min(closest, float(np.linalg.norm(vehicles.pos_ned_m[0] - vehicles.pos_ned_m[1])))
    return closest


# every phase of the decision grid (4 m of closing per decision), in line and 1 m apart
HEAD_ON = [(40.0 + k * 0.2, east) for k in range(21) for east in (0.0, 1.0)]


def test_two_peers_closing_head_on_keep_apart_with_the_braking_model() -> None:
    """The partition test's collision (2026-12-18) in closed loop: with the world's one-step peer
    rules an accelerating vehicle pair meets (the simulator's collision distance is 2 m in the
    shipped worlds); with the braking model both reverse in time and stay beyond it."""
    assert min(_closest_head_on_m(INSTANT, gap, east, 3.0) for gap, east in HEAD_ON) < 2.0
    braking = dataclasses.replace(INSTANT, brake_accel_m_s2=3.0)
    assert min(_closest_head_on_m(braking, gap, east, 3.0) for gap, east in HEAD_ON) > INSTANT.separation_m
    assumed_lower = dataclasses.replace(INSTANT, brake_accel_m_s2=2.5)  # the agent's default, a PX4 vehicle
    assert min(_closest_head_on_m(assumed_lower, gap, east, 3.0) for gap, east in HEAD_ON) > INSTANT.separation_m


def _crossing_m(cfg: SafetyConfig, angle_deg: float, phase_s: float, offset_m: float, delay_s: float) -> float:
    """Two UAVs whose goals lie across each other's path (UAV 1's line at ``angle_deg`` to UAV 0's,
    shifted ``offset_m``), each flying the axis move toward its goal (a discrete policy's,
    which switches axis as the goal's bearing turns), deciding at its own phase of the 0.5 s
    grid (UAV 1 ``phase_s`` after UAV 0) and knowing the other from its last team message at
    least ``delay_s`` old, extrapolated at its velocity then (the bus): the least distance (m)."""
    ang = np.radians(angle_deg)
    start = np.array([[-30.0, 0.0, -20.0], [-30.0 * np.cos(ang) + offset_m, -30.0 * np.sin(ang), -20.0]])
    goals = np.array([[60.0, 0.0, -20.0], [-2.0 * start[1, 0], -2.0 * start[1, 1], -20.0]])
    vehicles = MulticopterBatch(start.copy())
    limits = MulticopterLimits(accel_xy_m_s2=np.full(2, 3.0))
    dt = cfg.horizon_s / SUBSTEPS
    sent = [[(0.0, start[i].copy(), np.zeros(3))] for i in range(2)]  # (stamp s, pos, vel) per UAV
    cmd, closest = np.zeros((2, 3)), np.inf
    for k in range(int(40.0 / dt)):
        t = k * dt
        for i, phase in enumerate((0.0, phase_s)):
            grid = (t - phase) / cfg.horizon_s
            if t < phase - 1e-9 or abs(grid - round(grid)) > 1e-6:
                continue
            stamp, pos, vel = ([m for m in sent[1 - i] if m[0] <= t - delay_s + 1e-9] or sent[1 - i][:1])[-1]
            to_goal = goals[i] - vehicles.pos_ned_m[i]
            axis = int(np.argmax(np.abs(to_goal[:2])))
            asked = np.zeros(3)
            asked[axis] = 4.0 * np.sign(to_goal[axis])
            peer = PeerEstimate(pos + vel * (t - stamp), vel)
            safe = apply_safety(vehicles.pos_ned_m[i], asked, [], [peer], cfg, vehicles.vel_ned_m_s[i].copy())
            cmd[i] = safe.vel_ned_m_s
            sent[i].append((t, vehicles.pos_ned_m[i].copy(), vehicles.vel_ned_m_s[i].copy()))
        vehicles.step(cmd, np.full(2, np.nan), np.zeros(2), np.ones(2, bool), limits=limits, dt_s=dt)
        closest = min(closest, float(np.linalg.norm(vehicles.pos_ned_m[0] - vehicles.pos_ned_m[1])))
    return closest


CROSSINGS = [(angle, phase, offset) for angle in (90.0, 135.0, 60.0, 30.0) for phase in (0.0, 0.2, 0.4)
             for offset in (0.0, 1.5, 3.0)]


def test_peers_crossing_paths_on_late_team_messages_keep_apart_with_the_peer_speed_margin() -> None:
    """The gap benchmark's collision (2026-12-18) in closed loop: two UAVs crossing each other's
    path, each knowing the other from team messages 0.4 s old. Extrapolated at the velocity of
    the message alone, the peer's turns and acceleration catch the rule out; grown by the peer
    speed margin along the path, the two stay beyond the 2 m collision distance."""
    braking = dataclasses.replace(INSTANT, brake_accel_m_s2=3.0, peer_reflex_m=4.0)
    no_margin = dataclasses.replace(braking, peer_speed_margin_m_s=0.0)
    assert min(_crossing_m(no_margin, a, p, o, 0.4) for a, p, o in CROSSINGS) < 2.0
    assert min(_crossing_m(braking, a, p, o, 0.4) for a, p, o in CROSSINGS) > 2.0
    assert min(_crossing_m(braking, a, p, o, 0.0) for a, p, o in CROSSINGS) > INSTANT.separation_m
    with pytest.raises(ValueError, match="peer_speed_margin_m_s"):
        dataclasses.replace(braking, peer_speed_margin_m_s=-0.5)


def test_reach_path_overshoots_a_reversal_by_v_squared_over_2a() -> None:
    points, times = reach_path(np.zeros(3), NORTH, -NORTH, 0.5, 3.0)
    assert points[:, 0].max() == pytest.approx(16.0 / 6.0, abs=0.01)
    assert np.all(np.diff(times) > 0) and times[0] > 0
    # commanded what it flies: straight on for the horizon, then braking to rest 16/6 m further
    straight, _ = reach_path(np.zeros(3), NORTH, NORTH, 0.5, 3.0)
    assert np.allclose(straight[15], [2.0, 0.0, 0.0]) and np.allclose(straight[-1], [2.0 + 16.0 / 6.0, 0.0, 0.0])
    # at rest, holding: it stays where it is
    rest, _ = reach_path(np.ones(3), np.zeros(3), np.zeros(3), 0.5, 3.0)
    assert np.allclose(rest, 1.0)


def test_the_geofence_brakes_in_time() -> None:
    fence = dataclasses.replace(INSTANT, fence_max_ned=(10.0, 500.0, 0.0), brake_accel_m_s2=3.0)
    # 4 m inside the margin (9 m): 2 m of travel is inside, braking to rest after it (4.67 m) is not
    here = np.array([5.0, 0.0, -20.0])
    assert apply_safety(here, NORTH, [], [], dataclasses.replace(fence, brake_accel_m_s2=None), NORTH).fired == []
    braked = apply_safety(here, NORTH, [], [], fence, NORTH)
    assert braked.fired == ["geofence"] and braked.vel_ned_m_s[0] == 0.0


def test_without_a_usable_vehicle_velocity_the_world_rule_applies() -> None:
    cfg = dataclasses.replace(INSTANT, brake_accel_m_s2=3.0)
    obstacle = ObstacleEstimate(np.array([11.0, 0.0, -20.0]), np.zeros(3), 5.0)
    here = np.array([0.0, 0.0, -20.0])
    world = apply_safety(here, NORTH, [obstacle], [], INSTANT)
    assert world.fired == []  # 11 - 2 - 5 = 4 m > d_s; braking to rest after: 11 - 4.67 - 5 < d_s
    assert apply_safety(here, NORTH, [obstacle], [], cfg, np.array([np.nan, 0.0, 0.0])).fired == []
    assert "obstacle_reflex" in apply_safety(here, NORTH, [obstacle], [], cfg, NORTH).fired


def test_bad_accelerations_are_refused_by_name() -> None:
    with pytest.raises(ValueError, match="brake_accel_m_s2"):
        dataclasses.replace(INSTANT, brake_accel_m_s2=0.0)
    with pytest.raises(ValueError, match="--brake-accel"):
        AgentOptions(uav=0, brake_accel_m_s2=-1.0)


def test_each_personality_names_the_acceleration_its_vehicles_fly() -> None:
    assert horizontal_accel_m_s2("px4") == 3.0  # MPC_ACC_HOR
    assert horizontal_accel_m_s2("ardupilot") == 2.5  # WPNAV_ACCEL 250 cm/s/s
    with pytest.raises(ValueError, match="unknown autopilot"):
        horizontal_accel_m_s2("inav")


def test_a_reflex_decision_logs_the_tracks_it_saw(tmp_path) -> None:
    """The agent's decision record carries the tracked obstacles when the reflex fired (to replay
    a near miss against the world's truth), and nothing more otherwise; it is plain JSON."""
    from sitl_bridge.agent.eventlog import EventLog, read_events
    from sitl_bridge.agent.runner import reflex_context

    track = ObstacleEstimate(np.array([11.0, 0.0, -20.0]), np.array([-1.5, 0.0, 0.0]), 5.0)
    assert reflex_context(["geofence"], [track]) == {}
    log = EventLog(tmp_path / "agent0.jsonl")
    log.write("decision", 1.0, safety=["obstacle_reflex"], **reflex_context(["obstacle_reflex"], [track]))
    log.close()
    (record,) = read_events(tmp_path / "agent0.jsonl")
    assert record["obstacle_tracks"] == [{"pos_ned_m": [11.0, 0.0, -20.0], "vel_ned_m_s": [-1.5, 0.0, 0.0],
                                          "radius_m": 5.0}]
