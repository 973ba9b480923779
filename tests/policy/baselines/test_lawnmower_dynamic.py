"""The lawnmower in dynamic worlds: it sweeps again when its sweep ends, and plans its lanes
again over the surviving UAVs when the team loses a UAV that had finished its first sweep (a
failed flag faked through ``state.uav_failed``, the field the attrition world provides; a UAV lost
mid-sweep hands its lanes over instead: ``test_lane_handover.py``)."""

from __future__ import annotations

import numpy as np

from policy.baselines.base import UAV_FAILED_FIELD, lost_uavs
from policy.baselines.lawnmower import Lawnmower
from policy.baselines.sweep_plan import effective_radius, search_region
from sim.env import SearchEnv
from tests.conftest import scenario_with
from tests.policy.baselines.polylines import distance_to_polyline


def _open_world(**tables):
    """paper-random without obstacles (run without auto-reset, a world flies on after its end)."""
    return scenario_with("paper-random", random_layout={"n_obstacles": 0, "n_moving_obstacles": 0}, **tables)


def test_the_lawnmower_sweeps_again_when_its_sweep_ends() -> None:
    scenario = _open_world(episode={"time_limit_steps": 300, "max_steps": 320})
    env = SearchEnv(scenario, n_envs=2, seed=0, autoreset=False)
    obs = env.reset()
    controller = Lawnmower()
    controller.reset(env)
    y = []
    for _ in range(300):
        obs, *_ = env.step(controller.act(env, obs))
        y.append(env.state.uav_pos[0, 0, 1])
    y = np.array(y)
    north = int(np.argmax(y))
    lo, hi = search_region(scenario)
    assert y[north] > hi[1] - 3.0  # the first pass reached the north end of the region
    south = north + int(np.argmin(y[north:]))
    assert y[south] < lo[1] + 3.0  # then it flew the sweep back south
    assert y[south:].max() > hi[1] - 3.0  # and north again
    assert controller.index[0, 0] <= controller.count[0, 0]


def _covered(waypoints: np.ndarray, count: int, points: np.ndarray) -> np.ndarray:
    """Distance from points (N,3) to the polyline of the first ``count`` waypoints."""
    return distance_to_polyline(points, waypoints[:count])


def test_lost_uavs_reads_the_failed_flag_and_crashes() -> None:
    env = SearchEnv(_open_world(), n_envs=3, seed=0)
    env.reset()
    assert not lost_uavs(env).any()  # today's world: no failed flag at all
    env.state.uav_active[2, 3] = False  # a crash
    failed = np.zeros((3, env.n_uav), bool)
    failed[1, 0] = True
    setattr(env.state, UAV_FAILED_FIELD, failed)
    lost = lost_uavs(env)
    assert lost[1, 0] and lost[2, 3] and lost.sum() == 2


def test_after_a_loss_the_survivors_loops_cover_the_whole_region_again() -> None:
    scenario = _open_world()
    env = SearchEnv(scenario, n_envs=2, seed=0, autoreset=False)
    obs = env.reset()
    controller = Lawnmower()
    controller.reset(env)
    for _ in range(30):
        obs, *_ = env.step(controller.act(env, obs))
    team_plan, index = controller.waypoints.copy(), controller.index.copy()
    failed = np.zeros((2, env.n_uav), bool)
    failed[0, 1] = True  # world 0 loses UAV 1; world 1 keeps its team
    cycle_end = controller.plan.cycle_end
    # where it fails: at the end of its first sweep, so there is nothing to hand over
    env.state.uav_pos[0, 1] = controller.plan.waypoints[1, int(cycle_end[1]) - 1]
    setattr(env.state, UAV_FAILED_FIELD, failed)
    controller.act(env, obs)
    K = team_plan.shape[2]  # no loss, no new plan (the padding may have grown for world 0)
    assert np.array_equal(controller.waypoints[1, :, :K], team_plan[1])
    assert np.array_equal(controller.count[1], controller.plan.count)
    assert controller.count[0, 1] == 1  # the failed UAV's plan is to stay put
    survivors = [0, 2, 3]
    for u in survivors:  # their first sweeps stay as they were, and so does their progress in them
        c = int(cycle_end[u])
        assert np.array_equal(controller.waypoints[0, u, :c], team_plan[0, u, :c])
        assert controller.index[0, u] >= index[0, u] and controller.index[0, u] < c
    # between them the survivors' new loops cover the whole region, UAV 1's strip included
    lo, hi = search_region(scenario)
    points = np.random.default_rng(0).uniform(lo, hi, size=(3000, 3))
    loops = [controller.waypoints[0, u, int(cycle_end[u]) - 1:] for u in survivors]
    lengths = [int(controller.count[0, u] - cycle_end[u]) + 1 for u in survivors]
    dist = np.min([_covered(w, n, points) for w, n in zip(loops, lengths, strict=True)], axis=0)
    r_eff = effective_radius(scenario.uav.radar_range, scenario.uav.speed, scenario.sensing.target_detection_prob)
    assert dist.max() <= r_eff + 1e-9
    # and the survivors fly on: the failed UAV is held, the others move
    obs, *_ = env.step(controller.act(env, obs))
    before = env.state.uav_pos.copy()
    actions = controller.act(env, obs)
    env.step(actions)
    moved = np.linalg.norm(env.state.uav_pos[0] - before[0], axis=-1) > 1e-9
    assert moved[survivors].all()
