"""World dynamics: the reflex of eq. 14, border reset of eq. 16, collisions, motion, sensing."""

from __future__ import annotations

import numpy as np
import pytest

from sim.actions import ACTION_SETS, action_set_for, nearest_discrete_action
from sim.env import SearchEnv
from sim.layout import reset_worlds
from sim.sensing import sense_obstacles
from sim.state import allocate_state
from sim.world import step_world
from tests.conftest import scenario_with

ONE_UAV = {"starts": [[5.0, 5.0, 1.5]], "speed": 0.2}


def _one_uav(obstacles: list[dict], **uav: object):
    return scenario_with("paper", uav={**ONE_UAV, **uav}, obstacles=obstacles,
                         targets=[{"position": [13.0, 13.0, 2.5]}])


def _world(scenario):
    state = allocate_state(scenario, 1)
    reset_worlds(scenario, state, np.array([0]), np.random.default_rng(0))
    return state


def test_paper5_is_the_spherical_reading_of_table_2() -> None:
    dirs = ACTION_SETS["paper5"].directions
    assert np.allclose(dirs, [[0, 1, 0], [1, 0, 0], [-1, 0, 0], [0, 0, 1], [0, 0, -1]])
    assert action_set_for("axis6+hover").n == 7
    cont = ACTION_SETS["continuous"].displacement(np.array([[3.0, 4.0, 0.0], [np.nan, 0, 0]]), 0.2)
    assert np.allclose(np.linalg.norm(cont, axis=1), [0.2, 0.0])
    assert nearest_discrete_action(ACTION_SETS["axis6+hover"], np.array([[0.0, -0.3, 0.1]]))[0] == 3


def test_reflex_reverses_the_action_near_an_obstacle() -> None:
    # Obstacle surface 0.1 ahead of the proposed position: within d_s = 0.2, so fly back.
    s = _one_uav([{"position": [5.0, 5.8, 1.5], "radius": 0.5}])
    state = _world(s)
    ev = step_world(s, state, np.array([[[0.0, 0.2, 0.0]]]), np.random.default_rng(0))
    assert ev.reflex[0, 0] and not ev.collided[0, 0]
    assert np.allclose(state.uav_pos[0, 0], [5.0, 4.8, 1.5])


def test_reflex_escapes_when_the_reversed_move_is_no_safer() -> None:
    # Surface 0.15 away, beside the UAV: +x and -x both end 0.192 from it (within d_s = 0.2).
    # Reversing would keep the UAV at the obstacle; it flies its step straight away instead.
    s = _one_uav([{"position": [5.0, 5.45, 1.5], "radius": 0.3}])
    state = _world(s)
    ev = step_world(s, state, np.array([[[0.2, 0.0, 0.0]]]), np.random.default_rng(0))
    assert ev.reflex[0, 0] and ev.moved[0, 0] and not ev.collided[0, 0]
    assert np.allclose(state.uav_pos[0, 0], [5.0, 4.8, 1.5])
    assert np.allclose(ev.displacement[0, 0], [0.0, -0.2, 0.0])


def test_escape_from_an_obstacle_closing_in_avoids_the_collision_a_reversal_causes() -> None:
    # The case met in evaluation: a UAV climbing away from a moving obstacle just below it.
    # The climb ends within d_s of the (moved) obstacle; its reversal would dive into it.
    s = _one_uav([{"position": [4.76, 5.1, 1.16], "radius": 0.5}], starts=[[5.0, 5.0, 1.6]])
    state = _world(s)
    ev = step_world(s, state, np.array([[[0.0, 0.0, 0.2]]]), np.random.default_rng(0))
    assert ev.reflex[0, 0] and not ev.collided[0, 0] and state.uav_active[0, 0]
    away = np.array([0.24, -0.1, 0.44])
    assert np.allclose(ev.displacement[0, 0], 0.2 * away / np.linalg.norm(away))


def test_no_reflex_when_far_and_collision_without_reflex() -> None:
    s = _one_uav([{"position": [5.0, 5.8, 1.5], "radius": 0.5}])
    state = _world(s)
    ev = step_world(s, state, np.array([[[0.0, 0.0, 0.2]]]), np.random.default_rng(0))
    assert not ev.reflex.any()
    state = _world(s)
    ev = step_world(s, state, np.array([[[0.0, 0.2, 0.0]]]), np.random.default_rng(0), reflex_enabled=False)
    ev = step_world(s, state, np.array([[[0.0, 0.2, 0.0]]]), np.random.default_rng(0), reflex_enabled=False)
    assert ev.collided[0, 0] and not state.uav_active[0, 0]
    before = state.uav_pos.copy()
    step_world(s, state, np.array([[[0.0, 0.2, 0.0]]]), np.random.default_rng(0))
    assert np.array_equal(state.uav_pos, before), "a crashed UAV must not move"


def test_border_crossing_resets_to_previous_position() -> None:
    s = scenario_with("paper", uav={"starts": [[13.9, 5.0, 1.5]]}, targets=[{"position": [1.0, 1.0, 1.0]}])
    state = _world(s)
    ev = step_world(s, state, np.array([[[0.2, 0.0, 0.0]]]), np.random.default_rng(0))
    assert ev.border[0, 0] and not ev.moved[0, 0]
    assert np.allclose(state.uav_pos[0, 0], [13.9, 5.0, 1.5])


def _two_uavs(gap: float, peer_reflex: bool):
    return scenario_with("paper", uav={"starts": [[5.0, 5.0, 1.5], [5.0, 5.0 + gap, 1.5]], "separation": 0.2,
                                       "peer_reflex": peer_reflex},
                         obstacles=[], targets=[{"position": [13.0, 13.0, 2.5]}])


def test_uav_uav_collision_crashes_both() -> None:
    s = _two_uavs(0.5, peer_reflex=False)
    state = _world(s)
    ev = step_world(s, state, np.array([[[0, 0.2, 0], [0, -0.2, 0]]]), np.random.default_rng(0))
    assert ev.collided.all() and not state.uav_active.any()


def test_peer_reflex_reverses_head_on_moves() -> None:
    s = _two_uavs(0.5, peer_reflex=True)
    state = _world(s)
    ev = step_world(s, state, np.array([[[0, 0.2, 0], [0, -0.2, 0]]]), np.random.default_rng(0))
    assert ev.reflex.all() and not ev.collided.any() and state.uav_active.all()
    assert np.allclose(state.uav_pos[0, :, 1], [4.8, 5.7]), "both flew the reversed move"


def test_peer_reflex_spares_a_uav_moving_away_and_one_hovering() -> None:
    # Proposed gap 0.5 + 0.2 - 0.2 = 0.5 > 0.4: no reflex; UAV 0 flees as UAV 1 closes in.
    s = _two_uavs(0.5, peer_reflex=True)
    state = _world(s)
    ev = step_world(s, state, np.array([[[0, -0.2, 0], [0, -0.2, 0]]]), np.random.default_rng(0))
    assert not ev.reflex.any()
    s = _two_uavs(0.35, peer_reflex=True)  # UAV 0 hovers, UAV 1 approaches to 0.15 -> 1 reverses
    state = _world(s)
    ev = step_world(s, state, np.array([[[0, 0, 0], [0, -0.2, 0]]]), np.random.default_rng(0))
    assert ev.reflex.tolist() == [[False, True]] and np.isclose(state.uav_pos[0, 1, 1], 5.55)
    s = _two_uavs(0.35, peer_reflex=True)  # both fly -y, 0.35 apart after: 1 closes in on 0, 0 flees
    state = _world(s)
    ev = step_world(s, state, np.array([[[0, -0.2, 0], [0, -0.2, 0]]]), np.random.default_rng(0))
    assert ev.reflex.tolist() == [[False, True]], "the follower is reversed, the fleeing UAV is not"


def test_patrol_moves_between_waypoints_and_turns() -> None:
    s = _one_uav([{"position": [3.0, 7.0, 2.5], "radius": 0.5, "motion": "patrol",
                   "waypoints": [[3.0, 7.0, 2.5], [4.0, 7.0, 2.5]], "speed": 0.3}])
    state = _world(s)
    xs = []
    for _ in range(8):
        step_world(s, state, np.zeros((1, 1, 3)), np.random.default_rng(0))
        xs.append(state.obstacle_pos[0, 0, 0])
    assert np.allclose(xs[:4], [3.3, 3.6, 3.9, 4.0])
    assert np.allclose(xs[4:6], [3.7, 3.4])
    assert np.all(np.array(xs) >= 3.0 - 1e-9) and np.all(np.array(xs) <= 4.0 + 1e-9)


@pytest.mark.parametrize("motion", ["bounce", "random_walk"])
def test_moving_obstacles_and_targets_stay_inside(motion: str) -> None:
    obstacle = {"position": [7.0, 7.0, 1.5], "radius": 0.5, "motion": motion,
                "velocity": [0.3, 0.25, 0.1], "speed": 0.3}
    target = {"position": [7.0, 3.0, 1.5], "motion": motion, "velocity": [0.2, -0.3, 0.05], "speed": 0.3}
    s = scenario_with("paper", uav=ONE_UAV, obstacles=[obstacle], targets=[target])
    state = _world(s)
    start_target = state.target_pos.copy()
    rng = np.random.default_rng(1)
    for _ in range(300):
        step_world(s, state, np.zeros((1, 1, 3)), rng)
        assert np.all(state.obstacle_pos >= 0.5 - 1e-9)
        assert np.all(state.obstacle_pos <= np.array([13.5, 13.5, 2.5]) + 1e-9)
        assert np.all(state.target_pos >= 0) and np.all(state.target_pos <= np.array([14, 14, 3]))
        expected_speed = 0.3 if motion == "random_walk" else np.linalg.norm(obstacle["velocity"])
        assert np.isclose(np.linalg.norm(state.obstacle_vel[0, 0]), expected_speed)
    assert not np.allclose(state.target_pos, start_target)


def test_radar_noise_and_detection_probability_statistics() -> None:
    s = scenario_with("paper", uav=ONE_UAV, targets=[{"position": [13.0, 13.0, 2.5]}],
                      obstacles=[{"position": [5.0, 6.5, 1.5], "radius": 0.5}],
                      sensing={"position_noise_sigma": 0.1, "velocity_noise_sigma": 0.0,
                               "obstacle_detection_prob": 0.7})
    state = _world(s)
    rng = np.random.default_rng(7)
    errors, hits, n = [], 0, 4000
    for _ in range(n):
        det = sense_obstacles(s, state, rng)
        if det.valid[0, 0, 0]:
            hits += 1
            errors.append(det.position[0, 0, 0] - state.obstacle_pos[0, 0])
    errors = np.array(errors)
    assert abs(hits / n - 0.7) < 0.03
    assert np.allclose(errors.mean(axis=0), 0.0, atol=0.01)
    assert np.allclose(errors.std(axis=0), 0.1, rtol=0.06)


def test_targets_found_within_radar_range_only() -> None:
    s = scenario_with("paper", uav={**ONE_UAV, "radar_range": 1.0}, obstacles=[],
                      targets=[{"position": [5.0, 6.1, 1.5]}, {"position": [12.0, 12.0, 1.5]}],
                      sensing={"target_detection_prob": 1.0})
    state = _world(s)
    ev = step_world(s, state, np.array([[[0.0, 0.2, 0.0]]]), np.random.default_rng(0))
    assert ev.new_targets[0, 0] == 1 and state.target_found[0].tolist() == [True, False]
    ev = step_world(s, state, np.array([[[0.0, 0.2, 0.0]]]), np.random.default_rng(0))
    assert ev.new_targets[0, 0] == 0, "a target is found once"


def test_time_limit_truncates_and_costs_r6() -> None:
    s = scenario_with("paper", episode={"time_limit_steps": 3, "max_steps": 5})
    env = SearchEnv(s, n_envs=2, seed=0)
    env.reset()
    hover_like = np.full((2, 4), 2, np.int64)  # -X: border-safe for a few steps, never finds a target
    for t in range(1, 6):
        _, reward, term, trunc, info = env.step(hover_like)
        late_cost = env.last_events is not None and t > 3
        if t < 5:
            assert not trunc.any()
        if late_cost:
            assert np.all(reward < -0.9), "each step past T costs delta5 * r6 = -1"
    assert trunc.all() and not term.any()
    assert info["episode"]["success"].tolist() == [False, False]


def test_escape_keeps_inside_the_space() -> None:
    # Cornered under the ceiling (z < 3) by an obstacle below: +x and -x both end within d_s.
    # The escape points mostly up; that part would leave the space and is dropped, so the UAV
    # slides sideways away from the obstacle instead of being reset by the border rule.
    s = _one_uav([{"position": [4.9, 5.0, 2.35], "radius": 0.45}], starts=[[5.0, 5.0, 2.9]])
    state = _world(s)
    ev = step_world(s, state, np.array([[[0.2, 0.0, 0.0]]]), np.random.default_rng(0))
    assert ev.reflex[0, 0] and not ev.border[0, 0] and not ev.collided[0, 0]
    away = np.array([0.1, 0.0, 0.55])
    assert np.allclose(ev.displacement[0, 0], [0.2 * away[0] / np.linalg.norm(away), 0.0, 0.0])
