"""bayes-search: the map update against hand-computed cases, the motion model against the world's
random walk, seeding, deconfliction, and a short evaluation on paper-random."""

from __future__ import annotations

import copy
import tracemalloc

import numpy as np
import pytest

from policy.baselines import get_baseline
from policy.baselines.bayes_search import BayesSearch
from policy.baselines.target_belief import (
    BeliefGrid,
    TargetBelief,
    _cell_samples,
    apply_misses,
    belief_grid,
    diffuse,
    random_walk_variance,
    region_fraction,
    target_motion_model,
)
from policy.evaluate import evaluate
from sim.env import SearchEnv
from sim.motion import move_objects
from sim.scenario import load_scenario
from tests.conftest import scenario_with


def test_two_cell_map_update_by_hand() -> None:
    """Two cells at 0.5 each; a sweep of cell A with P_d = 0.9 sees nothing; then one diffusion
    step with rate 0.1 (each cell sends a tenth of its mass to its neighbour)."""
    p = np.array([[[[0.5]], [[0.5]]]]).reshape(1, 2, 1, 1)
    apply_misses(p, np.array([1 - 0.9, 1.0]).reshape(1, 2, 1, 1))
    a, b = 0.5 * 0.1 / (0.5 * 0.1 + 0.5), 0.5 / (0.5 * 0.1 + 0.5)  # 1/11, 10/11
    assert p.ravel() == pytest.approx([a, b])
    diffuse(p, 0.1)
    assert p.ravel() == pytest.approx([a + 0.1 * (b - a), b - 0.1 * (b - a)])
    assert p.sum() == pytest.approx(1.0)
    # a second sweep of A with nothing found drains it further, the mass moving to B
    apply_misses(p, np.array([0.1, 1.0]).reshape(1, 2, 1, 1))
    a2 = (a + 0.1 * (b - a)) * 0.1
    assert p.ravel() == pytest.approx(np.array([a2, b - 0.1 * (b - a)]) / (a2 + b - 0.1 * (b - a)))


def test_radar_sweep_updates_the_cells_it_covers_with_the_detection_probability() -> None:
    """Cells A and C of a three-cell row hold the mass (B is empty); a radar of range 1.5 at the
    west edge covers A whole and never reaches C: A <- A (1 - P_d) / normaliser."""
    grid = BeliefGrid(cell=1.0, shape=(3, 1, 1), per_coarse=1)
    belief = TargetBelief(grid, np.array([1.0, 0.0, 1.0]).reshape(3, 1, 1), n_envs=2, detection_prob=0.9,
                          radar_range=1.5, diffusion_variance=0.0)
    pos = np.array([[[0.0, 0.5, 0.5]], [[0.0, 0.5, 0.5]]])
    belief.observe(pos, np.array([[True], [False]]))  # world 1's UAV was not searching
    assert belief.p[0].ravel() == pytest.approx([0.05 / 0.55, 0.0, 0.5 / 0.55])
    assert belief.p[1].ravel() == pytest.approx([0.5, 0.0, 0.5])
    belief.observe(pos, np.array([[True], [True]]))
    assert belief.p[0].ravel() == pytest.approx([0.005 / 0.505, 0.0, 0.5 / 0.505])
    belief.reset(np.array([True, False]))
    assert belief.p[0].ravel() == pytest.approx([0.5, 0.0, 0.5])


def test_diffusion_keeps_mass_and_spreads_at_the_rate_asked() -> None:
    p = np.zeros((1, 201, 1, 1))
    p[0, 100] = 1.0
    steps, rate = 50, 0.3
    for _ in range(steps):
        diffuse(p, rate)
    x = np.arange(201) - 100
    assert p.sum() == pytest.approx(1.0) and p.min() >= 0
    assert np.sum(p.ravel() * x ** 2) == pytest.approx(2 * rate * steps, rel=1e-9)  # var grows 2 rate per step
    wall = np.zeros((1, 3, 1, 1))
    wall[0, 0] = 1.0
    diffuse(wall, 2.0)  # several sub-steps; nothing leaves through the walls
    assert wall.sum() == pytest.approx(1.0) and wall.min() >= 0


def test_random_walk_variance_matches_the_world_motion() -> None:
    """The map's diffusion per step is the long-run spread of sim.motion's random walk."""
    rng = np.random.default_rng(0)
    n, speed, sigma = 4000, 0.1, 0.3
    pos = np.full((1, n, 3), 500.0)
    vel = rng.standard_normal((1, n, 3))
    vel *= speed / np.linalg.norm(vel, axis=-1, keepdims=True)
    args = (np.zeros((1, n)), np.full((1, n), 3, np.int8), np.full((1, n), speed), np.full((1, n), sigma),
            np.full(3, 1000.0), rng)
    for _ in range(100):  # past the heading's correlation time (1 / sigma^2 ~ 11 steps)
        move_objects(pos, vel, *args)
    start = pos.copy()
    for _ in range(200):
        move_objects(pos, vel, *args)
    per_step = np.var(pos - start, axis=1).mean() / 200
    model = random_walk_variance(speed, sigma, horizon_steps=10_000)
    assert model == pytest.approx(speed ** 2 * (2 / sigma ** 2 - 1) / 3)
    assert per_step == pytest.approx(model, rel=0.15)


def test_target_motion_model_from_the_scenario() -> None:
    assert target_motion_model(load_scenario("large")) == ("static", 0.0)
    moving = scenario_with("large", random_layout={"target_motion": "random_walk", "target_speed": 0.1})
    motion, variance = target_motion_model(moving)
    assert motion == "random_walk" and variance == pytest.approx(random_walk_variance(0.1, 0.3, 500))
    controller = BayesSearch()
    env = SearchEnv(moving, n_envs=1, seed=0)
    env.reset()
    controller.reset(env)
    assert controller.belief.rate == pytest.approx(variance / (2 * controller.grid.cell ** 2))


def test_prior_is_uniform_where_targets_are_placed() -> None:
    scenario = load_scenario("paper-random")
    env = SearchEnv(scenario, n_envs=1, seed=0)
    env.reset()
    controller = BayesSearch()
    controller.reset(env)
    p = controller.belief.p[0]
    assert p.sum() == pytest.approx(1.0)
    centres = controller.grid.centres()
    outside = (centres < 0.5 - 0.25).any(axis=-1) | (centres > np.asarray(scenario.space.size) - 0.25).any(axis=-1)
    assert np.all(p[outside] == 0.0)  # the random layout's margin
    near_start = np.linalg.norm(centres - np.asarray(scenario.uav.starts[0]), axis=-1) < 0.5
    assert np.all(p[near_start] == 0.0)  # and its clearance around the UAV starts
    inner = p[(~outside) & (p > 0)]
    assert inner.max() == pytest.approx(np.median(inner))


def test_region_fraction_by_slabs_equals_the_whole_grid_at_once() -> None:
    """The slab-by-slab prior equals the fraction computed over every cell's samples at once."""
    scenario = load_scenario("paper-random")
    grid = belief_grid(scenario)
    lo, hi = np.array([0.5, 0.25, 0.5]), np.array([9.0, 12.5, 2.0])
    starts = np.asarray(scenario.uav.starts, float)
    points = (np.floor(grid.centres() / grid.cell)[..., None, :] * grid.cell + _cell_samples(grid.cell, 4))
    inside = ((points >= lo) & (points <= hi)).all(axis=-1)
    for centre in starts:
        inside &= np.sum((points - centre) ** 2, axis=-1) >= 1.5 ** 2
    assert np.array_equal(region_fraction(grid, lo, hi, starts, 1.5), inside.mean(axis=-1))
    assert 0 < inside.mean() < 1


def test_set_up_memory_stays_small_on_the_largest_shipped_grid() -> None:
    """A deployed agent sets its bayes-search up in its own process: on ``swarm32`` (80 x 80 x 6
    fine cells) the set-up allocated 141 MB at its peak (the prior's sample points and a
    neighbour table for every cell); the map itself and its look tables are about 8 MB."""
    scenario = load_scenario("swarm32")
    env = SearchEnv(scenario, n_envs=1, seed=0)
    env.reset()
    controller = BayesSearch()
    tracemalloc.start()
    try:
        controller.reset(env)
        controller.act(env, np.zeros(0, np.float32))
        _, peak_bytes = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak_bytes < 24 * 2 ** 20, f"bayes-search set-up and first decision peaked at {peak_bytes / 2**20:.1f} MB"


def test_neighbours_are_the_cells_whose_footprints_can_overlap() -> None:
    """Every visit cell whose look footprint shares a fine cell with that of goal g is among
    :meth:`BayesSearch._neighbours` of g (the cells a claim at g can change the value of)."""
    scenario = load_scenario("moving-targets")
    env = SearchEnv(scenario, n_envs=1, seed=0)
    env.reset()
    controller = BayesSearch()
    controller.reset(env)
    for g in (0, 617, len(controller.centres) - 1):
        overlapping = np.flatnonzero(np.isin(controller.look_index, controller.look_index[g]).any(axis=1))
        assert set(overlapping) <= set(controller._neighbours(np.array([g]))[0].tolist())
        assert g in overlapping


def test_bayes_search_is_deterministic_under_a_seed() -> None:
    scenario = scenario_with("paper-random", random_layout={"target_motion": "random_walk", "target_speed": 0.1})
    runs = [evaluate(scenario, lambda: get_baseline("bayes-search", scenario, 0), 8, 3, n_envs=8) for _ in range(2)]
    for key in ("success", "steps_to_find_all", "path_length", "return"):
        assert np.array_equal(runs[0].per_episode[key], runs[1].per_episode[key])
    assert runs[0].summary["mean_path_length"] > 0


def _coarse_fine_cells(controller: BayesSearch, coarse: tuple[int, int, int]) -> tuple[slice, ...]:
    k = controller.grid.per_coarse
    return tuple(slice(c * k, (c + 1) * k) for c in coarse)


def test_two_uavs_do_not_pick_the_same_peak() -> None:
    """Two peaks, 0.6 and 0.4, 7 units apart, nothing else: UAV 0 (first in index order) goes for
    the larger; UAV 1, nearer the larger too, sees it discounted by UAV 0's claim and goes for
    the other. Without the claim UAV 1 would fly to the larger peak as well."""
    scenario = scenario_with("paper-random", random_layout={"n_obstacles": 0, "n_moving_obstacles": 0})
    env = SearchEnv(scenario, n_envs=1, seed=0)
    obs = env.reset()
    big, small = np.array([2, 9, 1]), np.array([9, 9, 1])  # visit cells (x, y, z), far north of the starts
    centre = lambda cell: (cell + 0.5) * scenario.space.cell_size  # noqa: E731

    def controller_with_peaks() -> BayesSearch:
        controller = BayesSearch()
        controller.reset(env)
        controller.act(env, obs)  # step 0 sets the map to the prior
        p = np.zeros_like(controller.belief.p[0])
        p[_coarse_fine_cells(controller, tuple(big))] = 0.6
        p[_coarse_fine_cells(controller, tuple(small))] = 0.4
        controller.belief.p[0] = p / p.sum()
        controller.goal[:] = -1
        return controller

    obs, *_ = env.step(np.zeros((1, env.n_uav), np.int64))
    controller = controller_with_peaks()
    controller.act(env, obs)
    goal_at = lambda c, u: c.centres[c.goal[0, u]]  # noqa: E731
    reach = scenario.uav.radar_range - 0.3  # a goal this close to a peak's centre sees all of it
    assert np.linalg.norm(goal_at(controller, 0) - centre(big)) <= reach
    assert np.linalg.norm(goal_at(controller, 1) - centre(small)) <= reach
    alone = controller_with_peaks()  # UAV 1 choosing with nobody else's claim: the big peak
    alone._pick(env, np.array([[False, True, False, False]]), alone._padded(alone.belief.p),
                np.zeros((1, len(alone.centres)), bool))
    assert np.linalg.norm(goal_at(alone, 1) - centre(big)) <= reach


def test_bayes_search_never_reads_target_positions() -> None:
    scenario = scenario_with("paper-random", random_layout={"target_motion": "random_walk", "target_speed": 0.1})
    env = SearchEnv(scenario, n_envs=4, seed=4)
    obs = env.reset()
    honest, blind = BayesSearch(), BayesSearch()
    for ctl in (honest, blind):
        ctl.reset(env)
    poisoned = copy.copy(env)
    for _ in range(40):
        poisoned.state = env.state.copy()
        poisoned.state.target_pos[:] = np.nan
        poisoned.state.target_vel[:] = np.nan
        actions = honest.act(env, obs)
        assert np.array_equal(actions, blind.act(poisoned, obs))
        obs, *_ = env.step(actions)


def test_bayes_search_finds_the_static_targets_of_paper_random() -> None:
    scenario = load_scenario("paper-random")
    s = evaluate(scenario, lambda: get_baseline("bayes-search", scenario, 0), 20, 0, n_envs=20).summary
    assert s["success_rate"] >= 0.9, s
    assert s["collisions_per_episode"] == 0.0 and s["border_crossings_per_episode"] == 0.0
    assert s["mean_steps_to_find_all"] < scenario.episode.time_limit_steps / 2


@pytest.mark.parametrize("action_set", ["continuous", "paper5"])
def test_bayes_search_works_with_every_action_set(action_set: str) -> None:
    scenario = scenario_with("paper-random", uav={"action_set": action_set})
    s = evaluate(scenario, lambda: get_baseline("bayes-search", scenario, 0), 8, 0, n_envs=8).summary
    assert s["success_rate"] >= 0.75, s
    assert s["collisions_per_episode"] == 0.0 and s["border_crossings_per_episode"] == 0.0
    # paper5 can neither hover nor fly south: a UAV holding on a goal flies back and forth, and
    # the env's reflex now and then turns a move that crowds a peer (recorded: 2 in 8 episodes)
    assert s["reflexes_per_episode"] <= (0.5 if action_set == "paper5" else 0.0)
