"""Baselines: success rates on small seeded runs, sweep coverage geometry, the obstacle detour,
the greedy goal rule, seeding, and that no baseline peeks at hidden target positions."""

from __future__ import annotations

import copy
import itertools

import numpy as np
import pytest

from policy.baselines import BASELINE_NAMES, Controller, get_baseline
from policy.baselines.greedy_frontier import GreedyFrontier
from policy.baselines.lawnmower import Lawnmower
from policy.baselines.steering import Steering
from policy.baselines.sweep_plan import choose_geometry, effective_radius, plan_sweep, search_region
from policy.evaluate import evaluate
from sim.actions import action_set_for
from sim.env import SearchEnv
from sim.scenario import load_scenario
from tests.conftest import scenario_with


def _summary(scenario, name: str, episodes: int, seed: int = 0, n_envs: int = 50) -> dict:
    return evaluate(scenario, lambda: get_baseline(name, scenario, seed), episodes, seed, n_envs=n_envs).summary


def test_registry_names_and_unknown_name() -> None:
    scenario = load_scenario("paper")
    assert BASELINE_NAMES == ("random", "lawnmower", "greedy-frontier", "bayes-search", "noisy-lawnmower",
                              "herding-sweep", "drift-sweep", "pooled-sweep")
    for name in BASELINE_NAMES:
        assert isinstance(get_baseline(name, scenario, 0), Controller)
    with pytest.raises(ValueError, match=r"unknown baseline 'zigzag'.*lawnmower"):
        get_baseline("zigzag", scenario)


def test_lawnmower_finds_all_targets_on_paper_random() -> None:
    s = _summary(load_scenario("paper-random"), "lawnmower", 100)
    assert s["episodes"] == 100
    assert s["success_rate"] >= 0.95
    assert s["collisions_per_episode"] == 0.0 and s["reflexes_per_episode"] == 0.0
    assert s["border_crossings_per_episode"] == 0.0
    # a sweep north at 0.2 units/step over a 14-unit space: the last find comes within ~70 steps
    assert 30.0 < s["mean_steps_to_find_all"] < 70.0


@pytest.mark.parametrize(("base", "action_set"), [("paper", "paper5"), ("paper", "continuous"),
                                                   ("paper-random", "paper5"), ("paper-random", "continuous")])
def test_lawnmower_works_with_every_action_set(base: str, action_set: str) -> None:
    scenario = scenario_with(base, uav={"action_set": action_set})
    s = _summary(scenario, "lawnmower", 40, n_envs=40)
    assert s["success_rate"] >= 0.9, s
    assert s["collisions_per_episode"] == 0.0 and s["reflexes_per_episode"] == 0.0


def _lane_blocking_scenario():
    """paper, with a static obstacle sitting exactly on UAV 0's sweep lane (x = 2.125, z = 1.5)."""
    return scenario_with("paper", uav={"action_set": "axis6+hover"},
                         sensing={"target_detection_prob": 1.0, "obstacle_detection_prob": 1.0},
                         obstacles=[{"position": [2.125, 6.0, 1.5], "radius": 0.6}],
                         targets=[{"position": [2.0, 13.0, 1.5]}])


def test_lawnmower_detours_around_an_obstacle_on_its_lane() -> None:
    scenario = _lane_blocking_scenario()
    env = SearchEnv(scenario, n_envs=1, seed=0)
    obs = env.reset()
    controller = Lawnmower()
    controller.reset(env)
    closest = np.inf
    for _ in range(scenario.episode.time_limit_steps):
        obs, _, term, _, info = env.step(controller.act(env, obs))
        gap = np.linalg.norm(env.state.uav_pos[0, 0] - env.state.obstacle_pos[0, 0]) - 0.6
        closest = min(closest, gap)
        assert not env.last_events.reflex.any() and not env.last_events.collided.any()
        if term[0]:
            break
    assert term[0] and info["episode"]["success"][0]
    assert scenario.uav.avoid_distance < closest < 1.0  # it went round close by, not far away


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_two_uavs_flying_at_each_other_pass_instead_of_stepping_the_same_way(axis: int) -> None:
    start = np.array([6.0, 7.0, 1.5])
    offset = np.zeros(3)
    offset[axis] = 1.0 if axis == 2 else 3.0
    # without the world's peer reflex, so that the steering alone keeps them apart
    scenario = scenario_with("paper", uav={"action_set": "axis6+hover", "peer_reflex": False,
                                           "starts": [list(start - offset), list(start + offset)]},
                             obstacles=[], targets=[{"position": [1.0, 14.0, 1.0]}])
    env = SearchEnv(scenario, n_envs=1, seed=0, autoreset=False, backend="numpy")
    env.reset()
    steering = Steering(env)
    goals = env.state.uav_pos[0, ::-1].copy()[None]  # each flies to the other's start, head-on
    for _ in range(80):
        desired = np.clip(goals - env.state.uav_pos, -scenario.uav.speed, scenario.uav.speed)
        env.step(steering.choose(env, desired))
        gap = float(np.linalg.norm(env.state.uav_pos[0, 0] - env.state.uav_pos[0, 1]))
        assert gap > scenario.uav.separation and not env.last_events.collided.any()
    order = np.sign(env.state.uav_pos[0, 1, axis] - env.state.uav_pos[0, 0, axis])
    assert order == -1.0  # they passed each other (the same way both, they would face off for ever)


def test_flying_straight_into_the_obstacle_gets_stuck_in_the_reflex() -> None:
    """Why the detour exists: without it the env's reflex (eq. 14) bounces the UAV back forever."""
    scenario = _lane_blocking_scenario()
    env = SearchEnv(scenario, n_envs=1, seed=0)
    env.reset()
    north = np.full((1, env.n_uav), 2)  # axis6+hover index 2 = +Y
    env.state.uav_pos[0, 0] = [2.125, 1.0, 1.5]
    reflexes = 0
    for _ in range(80):
        env.step(north)
        reflexes += int(env.last_events.reflex[0, 0])
    assert reflexes > 10 and env.state.uav_pos[0, 0, 1] < 6.0


@pytest.mark.parametrize(("base", "tables"), [
    ("paper-random", {}), ("paper", {}), ("large", {}),
    ("paper-random", {"space": {"size": [14.0, 14.0, 8.0]}}),  # taller than one layer covers
    ("paper", {"space": {"size": [14.0, 14.0, 8.0]}}),  # paper5 (north only), several layers
    ("paper-random", {"uav": {"radar_range": 1.2}}),  # several lanes per strip
    ("paper", {"uav": {"radar_range": 1.2}}),  # paper5 rows stepping north
])
def test_sweep_plan_covers_the_search_region(base: str, tables: dict) -> None:
    scenario = scenario_with(base, **tables)
    plan = plan_sweep(scenario, action_set_for(scenario.uav.action_set))
    lo, hi = search_region(scenario)
    points = np.random.default_rng(0).uniform(lo, hi, size=(4000, 3))
    best = np.full(len(points), np.inf)
    for u in range(scenario.n_uav):
        wp = plan.waypoints[u, : plan.count[u]]
        for a, b in itertools.pairwise(wp):  # distance from every point to the segment a-b
            ab = b - a
            t = np.clip((points - a) @ ab / max(ab @ ab, 1e-12), 0.0, 1.0)
            best = np.minimum(best, np.linalg.norm(points - (a + t[:, None] * ab), axis=1))
    r_eff = effective_radius(scenario.uav.radar_range, scenario.uav.speed, scenario.sensing.target_detection_prob)
    assert best.max() <= r_eff + 1e-9 < scenario.uav.radar_range
    size = np.asarray(scenario.space.size)
    assert np.all(plan.waypoints >= 0) and np.all(plan.waypoints < size)
    if base == "paper":  # paper5 cannot fly south: no leg of the plan goes south
        for u in range(scenario.n_uav):
            assert np.all(np.diff(plan.waypoints[u, : plan.count[u], 1]) >= -1e-9)


def test_sweep_geometry_from_the_radar() -> None:
    scenario = load_scenario("paper-random")
    geo = choose_geometry(scenario, action_set_for("axis6+hover"))
    # 13 x 2 region (margin 0.5), 4 strips of 3.25: one lane per strip at mid height covers it
    assert geo.n_lanes == 1 and geo.altitudes == (1.5,)
    r_eff = effective_radius(2.0, 0.2, 0.9)
    assert r_eff == pytest.approx(np.sqrt(4.0 - 0.3 ** 2))  # k = 3 looks at p = 0.9
    assert geo.lane_half_width ** 2 + geo.layer_half_height ** 2 <= r_eff ** 2
    tall = choose_geometry(scenario_with("paper-random", space={"size": [14.0, 14.0, 8.0]}),
                           action_set_for("axis6+hover"))
    assert len(tall.altitudes) * tall.n_lanes >= 2


def test_greedy_frontier_picks_nearest_least_visited_unclaimed_cells() -> None:
    scenario = scenario_with("paper-random", random_layout={"n_obstacles": 0, "n_moving_obstacles": 0})
    env = SearchEnv(scenario, n_envs=1, seed=0)
    obs = env.reset()
    env.state.visits[:] = 1
    env.state.visits[0, 3, 1, 1] = 0  # near UAV 0 (1, 1, 2) and UAV 1 (4.5, 1, 2)
    env.state.visits[0, 4, 2, 1] = 0  # a little farther from both
    controller = GreedyFrontier()
    controller.reset(env)
    controller.act(env, obs)
    strides = np.array([14 * 3, 3, 1])
    near, far = np.array([3, 1, 1]) @ strides, np.array([4, 2, 1]) @ strides
    # UAV 0 picks first and takes the least-visited cell nearest to it, UAV 1 the other one
    assert controller.goal[0, 0] == near and controller.goal[0, 1] == far
    assert len(set(controller.goal[0].tolist())) == env.n_uav  # nobody shares a goal


def test_greedy_frontier_beats_random_on_paper_random() -> None:
    scenario = load_scenario("paper-random")
    greedy = _summary(scenario, "greedy-frontier", 40, n_envs=40)
    rand = _summary(scenario, "random", 40, n_envs=40)
    assert greedy["coverage"] > 2 * rand["coverage"]
    assert greedy["success_rate"] > rand["success_rate"]
    assert greedy["collisions_per_episode"] == 0.0 and greedy["border_crossings_per_episode"] == 0.0


def test_random_baseline_is_seeded_and_in_range() -> None:
    env = SearchEnv(load_scenario("paper"), n_envs=8, seed=0)
    obs = env.reset()
    a, b, c = (get_baseline("random", env.scenario, s) for s in (1, 1, 2))
    for ctl in (a, b, c):
        ctl.reset(env)
    first, second, other = a.act(env, obs), b.act(env, obs), c.act(env, obs)
    assert first.shape == (8, env.n_uav) and first.dtype == np.int64
    assert np.array_equal(first, second) and not np.array_equal(first, other)
    assert first.min() >= 0 and first.max() < env.action_set.n
    cont = SearchEnv(scenario_with("paper", uav={"action_set": "continuous"}), n_envs=4, seed=0)
    ctl = get_baseline("random", cont.scenario, 0)
    v = ctl.act(cont, cont.reset())
    assert v.shape == (4, cont.n_uav, 3)
    assert np.allclose(np.linalg.norm(v, axis=-1), cont.scenario.uav.speed)


@pytest.mark.parametrize("name", ["lawnmower", "greedy-frontier", "bayes-search"])
def test_baselines_never_read_target_positions(name: str) -> None:
    """Deployment knowledge: actions stay the same when the hidden target positions are garbage."""
    scenario = load_scenario("paper-random")
    env = SearchEnv(scenario, n_envs=6, seed=4)
    obs = env.reset()
    honest, blind = get_baseline(name, scenario), get_baseline(name, scenario)
    poisoned = copy.copy(env)
    for ctl in (honest, blind):
        ctl.reset(env)
    for _ in range(60):
        poisoned.state = env.state.copy()
        poisoned.state.target_pos[:] = np.nan
        poisoned.state.target_vel[:] = np.nan
        actions = honest.act(env, obs)
        assert np.array_equal(actions, blind.act(poisoned, obs))
        obs, *_ = env.step(actions)


def _run_one(scenario, controller, steps: int):
    env = SearchEnv(scenario, n_envs=1, seed=0)
    obs = env.reset()
    controller.reset(env)
    for _ in range(steps):
        obs, _, term, _, _ = env.step(controller.act(env, obs))
        if term[0]:
            return True, env
    return False, env


def test_lawnmower_watchdog_escapes_the_cross_track_trap() -> None:
    """A recorded paper5 layout: an obstacle just north-east of UAV 0's start, over its transit to
    the lane. Correcting cross-track error first keeps leading back under it; the watchdog's
    plain forward moves get the UAV past (without it the UAV never leaves y = 1)."""
    scenario = scenario_with("paper", sensing={"target_detection_prob": 1.0},
                             obstacles=[{"position": [2.47004992, 1.63568119, 1.61298188], "radius": 0.5996495}],
                             targets=[{"position": [2.0, 13.0, 1.5]}])
    steps = scenario.episode.time_limit_steps
    found, _ = _run_one(scenario, Lawnmower(), steps)
    stuck, env = _run_one(scenario, Lawnmower(stall_steps=10**6), steps)
    assert found and not stuck
    assert env.state.uav_pos[0, 0, 1] < 1.5


def test_the_noisy_lawnmower_deviates_at_its_rate_and_repeats() -> None:
    scenario = load_scenario("paper-random")
    env = SearchEnv(scenario, n_envs=32, seed=4)
    obs = env.reset()
    noisy, sweep = get_baseline("noisy-lawnmower", scenario, 7), get_baseline("lawnmower", scenario)
    noisy.reset(env)
    sweep.reset(env)
    differ = []
    for _ in range(40):  # both follow the same worlds: the sweep's plan is the noisy one's plan
        planned, flown = sweep.act(env, obs), noisy.act(env, obs)
        differ.append((planned != flown)[env.state.uav_active].mean())
        obs = env.step(planned)[0]
    assert 0.005 < float(np.mean(differ)) < 0.04  # 2 % of the draws, 6 of 7 of them another action
    twice = [_summary(scenario, "noisy-lawnmower", 20, seed=3, n_envs=20) for _ in range(2)]
    assert twice[0] == twice[1]
    assert twice[0]["success_rate"] >= 0.8
