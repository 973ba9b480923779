"""Handing a lost UAV's unswept lanes to its neighbours (:mod:`policy.baselines.lane_handover`):
the pieces are exactly the lost UAV's remainder, split between the nearest strips so that the
busier helper finishes no later than with any other split; nothing changes for the other UAVs;
a UAV lost after its first sweep hands nothing over; the batched lawnmower covers the lost strip
with its helpers' first sweeps; and the deployed agent computes the same plans."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from policy.baselines.lane_handover import (
    BISECTIONS,
    MAX_HELPERS,
    SPLIT_GRID,
    _split,
    after_losses,
    first_sweep_left,
    hand_over,
    helpers_of,
    leg_lengths,
    nearest_arc,
    path_length,
    sub_path,
    team_plan,
    transit_length,
)
from policy.baselines.lawnmower import Lawnmower
from policy.baselines.sweep_plan import effective_radius, plan_sweep, search_region
from sim.actions import action_set_for
from sim.env import SearchEnv
from sim.scenario import load_scenario
from sitl_bridge.agent.sweep_policy import LaneSweepPolicy
from tests.conftest import scenario_with
from tests.policy.baselines.polylines import distance_to_polyline


def _team(name: str = "attrition"):
    scenario = load_scenario(name)
    plan = plan_sweep(scenario, action_set_for(scenario.uav.action_set))
    return scenario, team_plan(plan, np.asarray(scenario.uav.starts, float), 0)


def _first_sweep(team, u: int) -> np.ndarray:
    return np.vstack([team.origin[u][None], team.waypoints[u][: team.cycle_end[u]]])


def test_path_helpers_measure_and_cut_polylines() -> None:
    origin, waypoints = np.zeros(3), np.array([[0.0, 4.0, 0.0], [3.0, 4.0, 0.0]])
    assert leg_lengths(origin, waypoints).tolist() == [4.0, 3.0]
    assert nearest_arc(origin, waypoints, np.array([1.0, 4.5, 0.0])) == pytest.approx(5.0)
    piece = sub_path(origin, waypoints, 2.0, 6.0)
    assert np.allclose(piece, [[0, 2, 0], [0, 4, 0], [2, 4, 0]]) and path_length(piece) == pytest.approx(4.0)
    assert transit_length(np.zeros(3), np.array([1.0, -2.0, 3.0])) == 6.0


def test_helpers_are_the_nearest_strips_in_the_row() -> None:
    _, team = _team()  # 8 strips west to east, UAV u in strip u
    members = np.ones(8, bool)
    members[3] = False
    assert helpers_of(team, 3, members) == [2, 4, 1, 5]
    assert helpers_of(team, 3, members, most=2) == [2, 4]
    members[[0, 1]] = False  # the western edge: the nearest members, from the east
    assert helpers_of(team, 0, members) == [2, 4, 5, 6]
    alone = np.zeros(8, bool)
    assert helpers_of(team, 3, alone) == []


@pytest.mark.parametrize("lost, step", [(3, 100), (0, 150), (6, 280)])
def test_the_pieces_are_the_lost_uavs_remainder_and_only_helpers_change(lost: int, step: int) -> None:
    scenario, team = _team()
    speed = scenario.uav.speed
    first = _first_sweep(team, lost)
    where = sub_path(first[0], first[1:], step * speed, step * speed)[0]  # on schedule at the loss
    members = np.ones(8, bool)
    members[lost] = False
    after = hand_over(team, lost, where, members, step, speed)
    assert after is not None
    helpers = helpers_of(team, lost, members)
    remainder = sub_path(first[0], first[1:], step * speed, path_length(first))
    samples = np.array([sub_path(remainder[0], remainder[1:], d, d)[0]
                        for d in np.linspace(0.0, path_length(remainder), 400)])
    on_some_share = np.zeros(len(samples), bool)
    for u in range(8):
        if u == lost:
            assert np.allclose(after.waypoints[u], where[None]) and after.cycle_end[u] == 1
        elif u in helpers and after.cycle_end[u] != team.cycle_end[u]:
            c = team.cycle_end[u]
            assert np.array_equal(after.waypoints[u][:c], team.waypoints[u][:c])  # its own sweep first
            assert np.array_equal(after.waypoints[u][-(len(team.waypoints[u]) - c):], team.waypoints[u][c:])
            assert after.wrap_to[u] == team.wrap_to[u]  # its loop: unchanged (it wraps inside its own sweep)
            share = after.waypoints[u][c - 1:after.cycle_end[u]]
            on_some_share |= distance_to_polyline(samples, share) < 1e-6
            # a transit there and a piece: no longer than the remainder and a flight across the space
            assert path_length(share) <= path_length(remainder) + float(np.sum(scenario.space.size))
        else:
            assert np.array_equal(after.waypoints[u], team.waypoints[u])
            assert after.cycle_end[u] == team.cycle_end[u]
    assert on_some_share.all()  # every point of the remainder is flown by a helper


def test_the_split_finishes_no_later_than_any_split_between_the_two_neighbours() -> None:
    scenario, team = _team()
    speed, lost, step = scenario.uav.speed, 3, 120
    first = _first_sweep(team, lost)
    where = sub_path(first[0], first[1:], step * speed, step * speed)[0]
    members = np.ones(8, bool)
    members[lost] = False
    after = hand_over(team, lost, where, members, step, speed)
    helpers = helpers_of(team, lost, members)

    def finish(u: int) -> float:
        return first_sweep_left(team, u, step, speed) + path_length(after.waypoints[u][team.cycle_end[u] - 1:
                                                                                      after.cycle_end[u]])
    makespan = max(finish(u) for u in helpers)
    remainder = sub_path(first[0], first[1:], step * speed, path_length(first))
    ends = {u: team.waypoints[u][team.cycle_end[u] - 1] for u in (2, 4)}
    loads = {u: first_sweep_left(team, u, step, speed) for u in (2, 4)}

    def cost(u: int, piece: np.ndarray) -> float:  # load, transit to the nearer end, the piece
        return loads[u] + min(transit_length(ends[u], piece[0]), transit_length(ends[u], piece[-1])) + \
            path_length(piece)
    total = path_length(remainder)
    alternatives = [cost(2, remainder), cost(4, remainder)]  # one neighbour does it all
    for cut in np.linspace(0.0, total, 97):
        head, tail = sub_path(remainder[0], remainder[1:], 0, cut), sub_path(remainder[0], remainder[1:], cut, total)
        alternatives += [max(cost(2, head), cost(4, tail)), max(cost(4, head), cost(2, tail))]
    assert makespan <= min(alternatives) + 0.02 * total  # the grid's resolution
    assert makespan < min(cost(2, remainder), cost(4, remainder)) - 0.25 * total  # sharing pays


def test_a_uav_lost_after_its_first_sweep_hands_nothing_over() -> None:
    scenario, team = _team()
    end = team.waypoints[2][team.cycle_end[2] - 1]
    members = np.ones(8, bool)
    members[2] = False
    assert hand_over(team, 2, end, members, 400, scenario.uav.speed) is None
    assert hand_over(team, 2, team.origin[2], np.zeros(8, bool), 10, scenario.uav.speed) is None  # no one left


def _fail_at(env: SearchEnv, world: int, uav: int, step: int) -> None:
    """Replace the drawn failures: only ``uav`` of ``world`` fails, at ``step``."""
    env.state.uav_failure_step[:] = -1
    env.state.uav_failure_step[world, uav] = step


def test_the_lawnmower_covers_a_lost_strip_with_its_helpers_first_sweeps() -> None:
    scenario = scenario_with("attrition", random_layout={"n_obstacles": 0, "n_moving_obstacles": 0})
    env = SearchEnv(scenario, n_envs=2, seed=3, autoreset=False)
    obs = env.reset()
    _fail_at(env, 0, 5, 90)
    controller = Lawnmower()
    controller.reset(env)
    flown = []
    for _ in range(scenario.episode.max_steps):
        obs, *_ = env.step(controller.act(env, obs))
        flown.append(env.state.uav_pos[0, [u for u in range(8) if u != 5]].copy())
    assert env.state.uav_failed[0, 5] and not env.state.uav_failed[1].any()
    assert np.array_equal(controller.count[1], controller.plan.count)  # no loss, no change
    flown = np.concatenate(flown)
    lo, hi = search_region(scenario)
    strip = np.random.default_rng(0).uniform([20.0, lo[1], lo[2]], [25.0, hi[1], hi[2]], size=(2000, 3))
    r_eff = effective_radius(scenario.uav.radar_range, scenario.uav.speed, scenario.sensing.target_detection_prob)
    reach = np.min(np.linalg.norm(strip[:, None, :] - flown[None, ::2, :], axis=-1), axis=1)
    ahead = strip[:, 1] > env.state.uav_pos[0, 5, 1] + scenario.uav.radar_range  # not seen by UAV 5 itself
    assert ahead.sum() > 100 and reach[ahead].max() <= r_eff + 0.25  # the helpers swept it


def test_the_deployed_lawnmower_hands_over_exactly_as_the_baseline() -> None:
    scenario = load_scenario("attrition")
    env = SearchEnv(scenario, n_envs=1, seed=0, autoreset=False, backend="numpy")
    obs = env.reset()
    _fail_at(env, 0, 4, 60)
    baseline = Lawnmower()
    for _ in range(61):
        obs, *_ = env.step(baseline.act(env, obs))
    assert env.state.uav_failed[0, 4]
    positions, step = env.state.uav_pos[0].copy(), int(env.state.step[0])
    baseline.act(env, obs)  # hears of the loss and hands over
    members = ~env.state.uav_failed[0]
    changed = 0
    for uav in np.flatnonzero(members).tolist():
        agent = LaneSweepPolicy(scenario, uav)
        before = agent.waypoints.copy()
        agent.plan_over(members, positions, step)
        count = int(baseline.count[0, uav])
        assert np.array_equal(agent.waypoints, baseline.waypoints[0, uav, :count])
        assert agent.wrap_to == int(baseline.wrap_to[0, uav]) and agent.index == 0  # flies on from where it was
        changed += not np.array_equal(before, agent.waypoints)
    assert changed >= 2  # the lost strip's neighbours on both sides took a share
    with pytest.raises(ValueError, match="not a member"):
        LaneSweepPolicy(scenario, 4).plan_over(members, positions, step)


def test_a_uav_lost_after_its_sweep_changes_only_the_loops_the_same_way_deployed() -> None:
    scenario, team = _team()
    members = np.ones(8, bool)
    members[2] = False
    positions = np.asarray(scenario.uav.starts, float).copy()
    positions[2] = team.waypoints[2][team.cycle_end[2] - 1]  # at the end of its first sweep
    agent = LaneSweepPolicy(scenario, 1)
    agent.plan_over(members, positions, 400)
    c = team.cycle_end[1]
    assert np.array_equal(agent.waypoints[:c], team.waypoints[1][:c])  # its first sweep as it was
    ends = np.array([w[k - 1] for w, k in zip(team.waypoints, team.cycle_end, strict=True)])
    ends[2] = positions[2]
    loops = plan_sweep(scenario, action_set_for(scenario.uav.action_set), starts=ends, members=members)
    assert np.array_equal(agent.waypoints[c:], loops.waypoints[1, : int(loops.count[1])])  # the team's new loop
    assert agent.wrap_to == c + int(loops.wrap_to[1])


def _greedy_split_one_order_at_a_time(remainder: np.ndarray, ends: list[np.ndarray],
                                      loads: list[float]) -> list[np.ndarray | None]:
    """The split as the module docstring words it, one order and one helper at a time (the
    reference the batched bisection of :func:`_split` must equal)."""
    total = path_length(remainder)
    grid = np.linspace(0.0, total, SPLIT_GRID + 1)
    points = np.array([sub_path(remainder[0], remainder[1:], g, g)[0] for g in grid])
    reach = np.array([[transit_length(end, p) for p in points] for end in ends])
    load = np.asarray(loads, float)

    def fill(order: tuple[int, ...], makespan: float) -> list[tuple[int, int, int]] | None:
        pieces, a = [], 0
        for k in order:
            if a >= SPLIT_GRID:
                break
            fits = [b for b in range(a + 1, SPLIT_GRID + 1)
                    if load[k] + min(reach[k, a], reach[k, b]) + (grid[b] - grid[a]) <= makespan]
            if fits:
                pieces.append((k, a, max(fits)))
                a = max(fits)
        return pieces if a >= SPLIT_GRID else None

    best = None
    for order in itertools.permutations(range(len(ends))):
        lo, hi = float(load.max()), float(load.max() + reach.max() + total)
        pieces = fill(order, hi)
        for _ in range(BISECTIONS):
            mid = 0.5 * (lo + hi)
            trial = fill(order, mid)
            lo, hi, pieces = (mid, hi, pieces) if trial is None else (lo, mid, trial)
        if pieces is not None and (best is None or hi < best[0] - 1e-9):
            best = (hi, pieces)
    out: list[np.ndarray | None] = [None] * len(ends)
    for k, a, b in best[1]:
        piece = sub_path(remainder[0], remainder[1:], grid[a], grid[b])
        out[k] = piece if reach[k, a] <= reach[k, b] else piece[::-1]
    return out


def test_the_batched_split_equals_the_greedy_bisection_one_order_at_a_time() -> None:
    rng = np.random.default_rng(7)
    for case in range(40):
        m = int(rng.integers(2, 9))
        remainder = np.cumsum(rng.normal(size=(m, 3)) * rng.choice([0.0, 1.0, 5.0], size=(m, 3)), axis=0)
        if m > 2 and case % 5 == 0:
            remainder[2] = remainder[1]  # a leg of zero length
        helpers = int(rng.integers(1, MAX_HELPERS + 1))
        ends = [rng.uniform(-10.0, 10.0, 3) for _ in range(helpers)]
        loads = list(rng.uniform(0.0, 30.0, helpers) * rng.integers(0, 2, helpers))
        expected = _greedy_split_one_order_at_a_time(remainder, ends, loads)
        got = _split(remainder, ends, loads)
        assert [p is None for p in got] == [p is None for p in expected], case
        for g, e in zip(got, expected, strict=True):
            assert g is None or np.allclose(g, e, rtol=0.0, atol=1e-9), case


def test_several_losses_at_once_plan_as_one_after_the_other() -> None:
    scenario, team = _team()
    speed, step = scenario.uav.speed, 110
    members = np.ones(8, bool)
    members[[2, 3, 6]] = False
    positions = np.array([sub_path(_first_sweep(team, u)[0], _first_sweep(team, u)[1:], step * speed,
                                   step * speed)[0] for u in range(8)])
    sweep = LaneSweepPolicy(scenario, 0)._sweep_from
    together = after_losses(team, [2, 3, 6], positions, members, step, speed, sweep)
    one_by_one = team
    for u in (2, 3, 6):
        one_by_one = after_losses(one_by_one, [u], positions, members, step, speed, sweep)
    assert together.cycle_end == one_by_one.cycle_end and together.wrap_to == one_by_one.wrap_to
    for a, b in zip(together.waypoints, one_by_one.waypoints, strict=True):
        assert np.array_equal(a, b)
    assert sum(together.cycle_end[u] > team.cycle_end[u] for u in np.flatnonzero(members)) >= 3  # helpers took shares
