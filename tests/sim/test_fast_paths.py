"""The env's fast paths give what the plain definitions give: incremental visit views equal
views computed from the grid, env observations equal the builder fed plain (C-ordered,
view-less) inputs as an agent feeds it, and the state's memory layout changes no number."""

from __future__ import annotations

import numpy as np
import pytest

from sim.env import SearchEnv
from sim.observation import ObservationInputs, build_observations
from sim.scenario import load_scenario
from sim.sensing import sense_obstacles
from sim.state import WorldState
from sim.visits import VisitViews, unvisited_blocks, unvisited_slabs, visit_code
from sim.world import step_world
from tests.conftest import scenario_with


def _random_actions(env: SearchEnv, rng: np.random.Generator) -> np.ndarray:
    if env.action_set.is_discrete:
        return rng.integers(0, env.action_set.n, size=(env.n_envs, env.n_uav))
    return rng.uniform(-0.3, 0.3, size=(env.n_envs, env.n_uav, 3))


@pytest.mark.parametrize("name", ["paper", "large"])
def test_incremental_visit_views_match_the_grid(name: str) -> None:
    env = SearchEnv(load_scenario(name), n_envs=6, seed=2, backend="numpy")  # the reference's VisitViews
    env.reset()
    rng = np.random.default_rng(0)
    for _ in range(220):  # past max_steps: auto-resets happen too
        env.step(_random_actions(env, rng))
        views = env._visit_views
        assert np.array_equal(views.code, visit_code(env.state.visits))
        assert np.array_equal(views.slabs, unvisited_slabs(env.state.visits))
        assert np.array_equal(views.blocks, unvisited_blocks(env.state.visits))


def test_several_uavs_entering_one_new_cell_count_it_once() -> None:
    views = VisitViews(2, (4, 4, 2))
    visits = np.zeros((2, 4, 4, 2), np.int32)
    cell = np.array([[5, 5, 5], [7, 9, 7]])  # env 0: three UAVs in cell 5; env 1: two in 7
    visits.reshape(2, -1)[0, 5] = 3
    visits.reshape(2, -1)[1, 7] = 2
    visits.reshape(2, -1)[1, 9] = 1
    views.entered(visits, cell, np.ones((2, 3), bool))
    assert np.array_equal(views.slabs, unvisited_slabs(visits))
    assert np.array_equal(views.blocks, unvisited_blocks(visits))
    # cells 7 and 9 are in columns 3 and 4 of env 1: two columns, in blocks (0, 3) and (2, 0)
    assert views.blocks[1].sum() == 16 - 2 and views.blocks[0].sum() == 16 - 1
    assert np.array_equal(views.code, visit_code(visits))


def _plain_observation(env: SearchEnv, det_rng: np.random.Generator) -> np.ndarray:
    """What an agent would build: C-ordered (E*U, ...) inputs, rows e*U + u, no views."""
    st = env.state
    E, U = env.n_envs, env.n_uav
    det = sense_obstacles(env.scenario, st, det_rng)
    B = E * U
    peer = np.array([[j for j in range(U) if j != i] for i in range(U)])
    inputs = ObservationInputs(
        own_pos=np.ascontiguousarray(st.uav_pos).reshape(B, 3), own_vel=np.ascontiguousarray(st.uav_vel).reshape(B, 3),
        obstacle_pos=np.ascontiguousarray(det.position).reshape(B, -1, 3),
        obstacle_vel=np.ascontiguousarray(det.velocity).reshape(B, -1, 3),
        obstacle_radius=np.ascontiguousarray(det.radius).reshape(B, -1),
        obstacle_valid=np.ascontiguousarray(det.valid).reshape(B, -1),
        peer_pos=st.uav_pos[:, peer].reshape(B, U - 1, 3), peer_valid=st.uav_active[:, peer].reshape(B, U - 1),
        visits=np.ascontiguousarray(st.visits), grid_index=np.repeat(np.arange(E), U),
        found_fraction=np.repeat(st.target_found.mean(axis=1), U), step=np.repeat(st.step, U).astype(float),
    )
    return build_observations(env.scenario, inputs).reshape(E, U, -1)


@pytest.mark.parametrize("name", ["paper", "paper-random", "large"])
def test_env_observations_equal_the_plain_builder(name: str) -> None:
    env = SearchEnv(load_scenario(name), n_envs=5, seed=4, backend="numpy")
    env.reset()
    rng = np.random.default_rng(1)
    for t in range(40):
        env.step(_random_actions(env, rng))
        if t % 8 == 0:  # the same radar draws for both: a fresh generator seeded t
            saved, env.rng = env.rng, np.random.default_rng(t)
            fast = env.observe()
            env.rng = saved
            plain = _plain_observation(env, np.random.default_rng(t))
            assert fast.flags.c_contiguous and fast.dtype == np.float32
            np.testing.assert_allclose(fast, plain, rtol=0, atol=1e-6)


def _c_ordered(state: WorldState) -> WorldState:
    return WorldState(**{k: np.array(v, order="C") for k, v in vars(state).items()})


def test_state_memory_layout_changes_nothing() -> None:
    scenario = scenario_with("paper", obstacles=[
        {"position": [7.0, 7.0, 1.5], "radius": 0.5, "motion": "bounce", "velocity": [0.3, 0.25, 0.1]},
        {"position": [3.0, 9.0, 1.5], "radius": 0.7, "motion": "random_walk", "speed": 0.2},
        {"position": [6.0, 4.0, 2.0], "radius": 0.5, "motion": "patrol", "speed": 0.1,
         "waypoints": [[4.0, 4.0, 2.0], [9.0, 4.0, 2.0]]}])
    env = SearchEnv(scenario, n_envs=3, seed=0, backend="numpy")
    env.reset()
    fast, plain = env.state, _c_ordered(env.state)
    assert not plain.uav_pos.T.flags.c_contiguous and fast.uav_pos.T.flags.c_contiguous
    rng = np.random.default_rng(3)
    for _ in range(60):
        disp = env.action_set.displacement(_random_actions(env, rng), scenario.uav.speed)
        ev_fast = step_world(scenario, fast, disp, np.random.default_rng(9))
        ev_plain = step_world(scenario, plain, disp, np.random.default_rng(9))
        for name in ("moved", "reflex", "collided", "border", "visit_count", "newly_found", "cell"):
            assert np.array_equal(getattr(ev_fast, name), getattr(ev_plain, name)), name
        for name, value in vars(fast).items():
            assert np.array_equal(value, getattr(plain, name)), name


@pytest.mark.parametrize("name", ["paper", "large"])
def test_the_generator_is_consumed_the_same_way_whatever_the_actions(name: str) -> None:
    """Paired evaluation relies on it: motion and sensing draws have fixed shapes."""
    a = SearchEnv(load_scenario(name), n_envs=3, seed=11, autoreset=False, backend="numpy")
    b = SearchEnv(load_scenario(name), n_envs=3, seed=11, autoreset=False, backend="numpy")
    a.reset()
    b.reset()
    rng_a, rng_b = np.random.default_rng(1), np.random.default_rng(2)
    for _ in range(40):
        a.step(_random_actions(a, rng_a))
        b.step(_random_actions(b, rng_b))
    assert not np.array_equal(a.state.uav_pos, b.state.uav_pos)
    assert a.rng.bit_generator.state == b.rng.bit_generator.state
    assert np.array_equal(a.state.obstacle_pos, b.state.obstacle_pos)


def test_patrols_that_differ_between_worlds_move_only_where_set() -> None:
    scenario = scenario_with("paper", obstacles=[
        {"position": [6.0, 4.0, 2.0], "radius": 0.5, "motion": "patrol", "speed": 0.1,
         "waypoints": [[4.0, 4.0, 2.0], [9.0, 4.0, 2.0]]}])
    every, some = (SearchEnv(scenario, n_envs=3, seed=0, backend="numpy") for _ in range(2))
    every.reset()
    some.reset()
    some.state.obstacle_motion[1, 0] = 0  # world 1: static (whole-row selection no longer applies)
    hover = np.zeros((3, 4, 3))
    for _ in range(3):
        step_world(scenario, every.state, hover, np.random.default_rng(0))
        step_world(scenario, some.state, hover, np.random.default_rng(0))
    assert np.allclose(every.state.obstacle_pos[:, 0], [[6.3, 4.0, 2.0]] * 3)
    assert np.array_equal(some.state.obstacle_pos[[0, 2], 0], every.state.obstacle_pos[[0, 2], 0])
    assert np.array_equal(some.state.obstacle_pos[1, 0], [6.0, 4.0, 2.0])


@pytest.mark.parametrize("n", [1000, 50_001])  # below and above the Box-Muller threshold
def test_float32_standard_normals_have_the_right_moments(n: int) -> None:
    from sim.sensing import standard_normal_f32

    raw = standard_normal_f32(np.random.default_rng(5), (n,))
    assert raw.dtype == np.float32 and raw.shape == (n,)
    x = raw.astype(np.float64)
    tol = 5 / np.sqrt(n)
    assert abs(x.mean()) < tol and abs(x.std() - 1) < tol
    assert abs(np.mean(np.abs(x) < 1) - 0.6827) < tol and abs(np.mean(x ** 4) - 3) < 20 * tol
    again = standard_normal_f32(np.random.default_rng(5), (n,))
    assert np.array_equal(again, raw)
