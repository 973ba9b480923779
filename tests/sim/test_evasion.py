"""Evasive targets (issue 12): hand-made cases of the flight away from the UAVs, the space and
obstacle rules, long seeded runs that never leave the space or enter an obstacle, the shipped
`evasive` scenario and its bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sim.env import SearchEnv
from sim.layout import reset_worlds
from sim.scenario import ScenarioError, load_scenario, scenario_text
from sim.state import allocate_state
from sim.world import move_world_objects, obstacle_surface_distance, step_world
from tests.conftest import scenario_with

FLEE = 0.8 * 0.2  # the default fraction of the paper's UAV speed


def _fixed(targets: list[dict], obstacles: list[dict] | None = None, starts: list[list[float]] | None = None):
    return scenario_with("paper", uav={"starts": starts or [[5.0, 5.0, 1.5]], "peer_reflex": False},
                         obstacles=obstacles or [], targets=targets)


def _evader(position: list[float], **extra: object) -> dict:
    return {"position": position, "motion": "evasive", "speed": 0.05, "sense_range": 3.0, **extra}


def _world(scenario, seed: int = 0):
    state = allocate_state(scenario, 1)
    reset_worlds(scenario, state, np.array([0]), np.random.default_rng(seed))
    return state


def _move(scenario, state, seed: int = 1) -> np.ndarray:
    before = state.target_pos.copy()
    move_world_objects(np.asarray(scenario.space.size), state, np.random.default_rng(seed),
                       scenario.uav.avoid_distance)
    return state.target_pos[0] - before[0]


def test_a_target_flies_straight_away_from_the_one_uav_it_senses() -> None:
    s = _fixed([_evader([7.0, 5.0, 1.5])])
    state = _world(s)
    flown = _move(s, state)
    assert np.allclose(flown[0], [FLEE, 0.0, 0.0], atol=1e-15)
    assert np.allclose(state.target_vel[0, 0], flown[0])


def test_the_nearest_uav_dominates_and_a_pincer_stops_the_target() -> None:
    # UAVs 1 unit west and 2 units east: pushes 1/1 east... west of it is the nearer, so it flies east
    s = _fixed([_evader([7.0, 5.0, 1.5])], starts=[[6.0, 5.0, 1.5], [9.0, 5.0, 1.5]])
    flown = _move(s, _world(s))
    assert flown[0, 0] == pytest.approx(FLEE) and np.allclose(flown[0, 1:], 0.0)
    pincer = _fixed([_evader([7.0, 5.0, 1.5])], starts=[[6.0, 5.0, 1.5], [8.0, 5.0, 1.5]])
    assert np.array_equal(_move(pincer, _world(pincer))[0], [0.0, 0.0, 0.0])


def test_without_a_uav_in_range_it_wanders_at_its_own_speed() -> None:
    s = _fixed([_evader([12.0, 12.0, 1.5])])  # 9.9 units from the UAV, sense range 3
    flown = _move(s, _world(s))
    assert np.linalg.norm(flown[0]) == pytest.approx(0.05)


def test_crashed_uavs_are_not_sensed() -> None:
    s = _fixed([_evader([7.0, 5.0, 1.5])])
    state = _world(s)
    state.uav_active[0, 0] = False
    assert np.linalg.norm(_move(s, state)[0]) == pytest.approx(0.05)


def test_a_wall_drops_the_component_that_would_leave_the_space() -> None:
    s = _fixed([_evader([13.9, 5.5, 1.5])], starts=[[12.9, 5.0, 1.5]])  # space x < 14
    state = _world(s)
    flown = _move(s, state)
    assert flown[0, 0] == 0.0 and flown[0, 1] > 0.0  # the x part of the flight is dropped
    assert 0.0 <= state.target_pos[0, 0, 0] < 14.0


def test_an_obstacle_ahead_reverses_the_flight_like_the_uav_reflex() -> None:
    obstacle = {"position": [9.0, 5.0, 1.5], "radius": 1.0}  # surface at x = 8.0
    s = _fixed([_evader([7.9, 5.0, 1.5])], obstacles=[obstacle], starts=[[6.5, 5.0, 1.5]])
    flown = _move(s, _world(s))
    assert np.allclose(flown[0], [-FLEE, 0.0, 0.0])


def pursue(env: SearchEnv, rng: np.random.Generator) -> np.ndarray:
    """axis6+hover: each UAV flies along the largest axis toward its nearest target (a random
    move one time in five)."""
    st = env.state
    to_target = st.target_pos[:, None] - st.uav_pos[:, :, None]  # (E,U,T,3)
    nearest = np.linalg.norm(to_target, axis=3).argmin(axis=2)
    heading = np.take_along_axis(to_target, nearest[:, :, None, None], axis=2)[:, :, 0]
    axis = np.abs(heading).argmax(axis=2)
    sign = np.take_along_axis(heading, axis[:, :, None], axis=2)[:, :, 0] < 0
    actions = 2 * axis + sign  # +x, -x, +y, -y, +z, -z
    return np.where(rng.random(actions.shape) < 0.2, rng.integers(0, 7, actions.shape), actions)


def _long_run(scenario, steps: int, seed: int) -> tuple[int, int]:
    """UAVs pursuing; asserts the invariants every step, returns (flights, flights away)."""
    env = SearchEnv(scenario, n_envs=4, seed=seed, backend="numpy")
    env.reset()
    rng = np.random.default_rng(seed)
    size = np.asarray(scenario.space.size)
    flights = away = 0
    flee = scenario.random_layout.target_flee_speed_frac * scenario.uav.speed
    for _ in range(steps):
        uav_before, target_before = env.state.uav_pos.copy(), env.state.target_pos.copy()
        active_before = env.state.uav_active.copy()
        _, _, terminated, truncated, _ = env.step(pursue(env, rng))
        pos = env.state.target_pos
        assert np.all(pos >= 0.0) and np.all(pos < size)
        surface = obstacle_surface_distance(pos, env.state.obstacle_pos, env.state.obstacle_radius)
        assert np.all(surface > 0.0)
        kept = ~(terminated | truncated)  # worlds not restarted by the autoreset
        flown = np.linalg.norm(pos - target_before, axis=2)
        dist = np.linalg.norm(target_before[:, :, None] - uav_before[:, None], axis=3)
        dist = np.where(active_before[:, None], dist, np.inf).min(axis=2)
        new_dist = np.linalg.norm(pos[:, :, None] - uav_before[:, None], axis=3)
        new_dist = np.where(active_before[:, None], new_dist, np.inf).min(axis=2)
        fled = kept[:, None] & np.isclose(flown, flee)
        flights += int(fled.sum())
        away += int((fled & (new_dist > dist)).sum())
    return flights, away


def test_long_runs_never_leave_the_space_or_enter_an_obstacle_and_flee_away() -> None:
    scenario = scenario_with("evasive", random_layout={"target_sense_range": 8.0, "n_moving_obstacles": 0,
                                                       "n_obstacles": 12})
    flights, away = _long_run(scenario, 600, 3)
    assert flights > 500
    assert away / flights > 0.9  # the rest (3 % here): flights reversed by the reflex, or between two UAVs


def test_evasive_scenario_is_large_with_evasive_targets() -> None:
    large, evasive = load_scenario("large"), load_scenario("evasive")
    rl = evasive.random_layout
    assert evasive.space == large.space and evasive.uav == large.uav
    assert rl.target_motion == "evasive" and rl.target_flee_speed_frac == 0.8
    assert rl.target_sense_range > evasive.uav.radar_range
    env = SearchEnv(evasive, n_envs=2, seed=0, backend="numpy")
    env.reset()
    assert np.allclose(env.state.target_flee_speed, 0.16) and np.allclose(env.state.target_sense_range, 4.5)


def test_an_episode_of_the_evasive_world_runs_through_the_uav_step() -> None:
    s = _fixed([_evader([7.0, 5.0, 1.5])])
    state = _world(s)
    step_world(s, state, np.zeros((1, 1, 3)), np.random.default_rng(0))
    assert np.allclose(state.target_pos[0, 0], [7.0 + FLEE, 5.0, 1.5])


def _modified(tmp_path: Path, base: str, old: str, new: str) -> Path:
    text, _ = scenario_text(base)
    assert old in text, old
    path = tmp_path / "bad.toml"
    path.write_text(text.replace(old, new, 1))
    return path


FLEE_KEY = "target_flee_speed_frac = 0.8"
RANGE_KEY = "target_sense_range = 4.5"


@pytest.mark.parametrize(("base", "old", "new", "key"), [
    ("evasive", FLEE_KEY, "target_flee_speed_frac = 1.2", "random_layout.target_flee_speed_frac"),
    ("evasive", FLEE_KEY, "target_flee_speed_frac = 0.0", "random_layout.target_flee_speed_frac"),
    ("evasive", RANGE_KEY, "target_sense_range = -1.0", "random_layout.target_sense_range"),
    ("evasive", RANGE_KEY, "", "random_layout.target_sense_range"),
    ("evasive", "target_speed_frac = 0.25", "target_speed_frac = 1.5", "random_layout.target_speed_frac"),
    ("large", 'target_motion = "static"', 'target_motion = "static"\ntarget_sense_range = 3.0',
     "random_layout.target_sense_range"),
    ("paper", "position = [2.0, 13.0, 1.5]", 'position = [2.0, 13.0, 1.5]\nmotion = "evasive"\nspeed = 0.05',
     "targets[0].sense_range"),
    ("paper", "position = [2.0, 13.0, 1.5]",
     'position = [2.0, 13.0, 1.5]\nmotion = "evasive"\nspeed = 0.3\nsense_range = 2.0', "targets[0].speed"),
    ("paper", "position = [2.0, 13.0, 1.5]",
     'position = [2.0, 13.0, 1.5]\nmotion = "evasive"\nspeed = 0.1\nsense_range = 2.0\nflee_speed_frac = 2.0',
     "targets[0].flee_speed_frac"),
    ("paper", "position = [2.0, 13.0, 1.5]", "position = [2.0, 13.0, 1.5]\nflee_speed_frac = 0.5",
     "targets[0].flee_speed_frac"),
])
def test_bad_evasion_values_name_the_file_and_key(tmp_path: Path, base: str, old: str, new: str, key: str) -> None:
    path = _modified(tmp_path, base, old, new)
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    assert f"'{key}'" in str(err.value) and str(path) in str(err.value)
