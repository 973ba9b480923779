"""The sweep patterns beside the lawnmower's coverage layout. The herding sweep: its lanes reach
every corner of the whole space (where fleeing targets end up), which the coverage layout does
not on ``evasive``; its waypoints lie on the step grid; its passes take the layers in turn; bad
action sets and radars are refused; it beats the lawnmower on seeded ``evasive`` episodes; the
deployed agent flies the same lanes. The drift sweep: every pass covers each lane's column from
floor to ceiling and more of the cross-section than a lawnmower pass; it finds wandering targets
sooner than the lawnmower."""

from __future__ import annotations

import dataclasses
import itertools
import logging

import numpy as np
import pytest

from policy.baselines.drift_sweep import DriftSweep
from policy.baselines.herding_sweep import HerdingSweep
from policy.baselines.lawnmower import Lawnmower
from policy.baselines.pooled_sweep import PooledSweep
from policy.baselines.sweep_plan import (
    choose_whole_space_geometry,
    dealt_lanes,
    effective_radius,
    plan_sweep,
    search_region,
)
from policy.evaluate import evaluate
from sim.actions import action_set_for
from sim.scenario import Scenario, load_scenario
from sitl_bridge.agent.sweep_policy import LaneSweepPolicy
from tests.conftest import scenario_with


def _plan(scenario: Scenario, pattern: str, **kwargs):
    return plan_sweep(scenario, action_set_for(scenario.uav.action_set), pattern=pattern, **kwargs)


def _lane_distance(points: np.ndarray, plan, members: np.ndarray | None = None) -> np.ndarray:
    """(P,) distance from each point (P,3) to the nearest straight leg of any member's looping plan."""
    best = np.full(len(points), np.inf)
    for u in range(plan.waypoints.shape[0]):
        if members is not None and not members[u]:
            continue
        wp = plan.waypoints[u, : int(plan.count[u])]
        for a, b in itertools.pairwise(wp):
            ab = b - a
            t = np.clip(((points - a) @ ab) / max(float(ab @ ab), 1e-12), 0.0, 1.0)
            best = np.minimum(best, np.linalg.norm(points - (a + t[:, None] * ab), axis=1))
    return best


def _whole_space_grid(scenario: Scenario, n: int = 41) -> np.ndarray:
    """Points over the whole closed space, its faces, edges and corners included, (P,3) world units."""
    size = np.asarray(scenario.space.size, float)
    axes = [np.linspace(0.0, size[0], n), np.linspace(0.0, size[1], n), np.linspace(0.0, size[2], 13)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


@pytest.mark.parametrize("name", ["evasive", "moving-targets", "paper-random", "large-teams"])
def test_the_lanes_reach_every_corner_of_the_whole_space(name: str) -> None:
    scenario = load_scenario(name)
    points = _whole_space_grid(scenario)
    reach = _lane_distance(points, _plan(scenario, "herding"))
    assert reach.max() <= scenario.uav.radar_range + 1e-9, points[np.argmax(reach)]


def test_the_coverage_layout_leaves_corners_of_the_space_out_of_reach() -> None:
    scenario = load_scenario("evasive")
    points = _whole_space_grid(scenario)
    coverage = _lane_distance(points, _plan(scenario, "coverage"))
    assert coverage.max() > scenario.uav.radar_range + 0.3  # the side walls' floor and ceiling, the end walls
    assert _lane_distance(points, _plan(scenario, "herding")).max() <= scenario.uav.radar_range + 1e-9


def test_evasive_layout_and_waypoints_on_each_uavs_step_grid() -> None:
    scenario = load_scenario("evasive")
    geo = choose_whole_space_geometry(scenario, action_set_for(scenario.uav.action_set))
    assert geo.n_lanes == 1 and len(geo.altitudes) == 2 and geo.end_slack == pytest.approx(0.2)
    plan = _plan(scenario, "herding")
    speed = scenario.uav.speed
    starts = np.asarray(scenario.uav.starts, float)
    for u in range(scenario.n_uav):
        steps = (plan.waypoints[u, : plan.count[u]] - starts[u]) / speed
        assert np.allclose(steps, np.round(steps), atol=1e-6)
    assert sorted(set(np.round(plan.waypoints[:, :, 2], 6).ravel()) - {3.0}) == [1.6, 4.4]  # toward floor and ceiling
    assert np.round(plan.waypoints[0, :, 1], 6).min() == 0.2 and np.round(plan.waypoints[0, :, 1], 6).max() == 39.8


def test_the_passes_take_the_layers_in_turn_and_the_plan_loops_forward() -> None:
    scenario = load_scenario("evasive")
    plan = _plan(scenario, "herding")
    wp = plan.waypoints[0, : plan.count[0]]
    loop = np.concatenate([wp, wp[plan.wrap_to[0]:], wp[plan.wrap_to[0]:]])
    passes = [(round(float(b[2]), 6), np.sign(b[1] - a[1])) for a, b in itertools.pairwise(loop)
              if abs(b[1] - a[1]) > 30.0]  # the north-south lane passes
    assert len(passes) >= 5
    assert all(p[1] != q[1] and p[0] != q[0] for p, q in itertools.pairwise(passes)), passes


def test_an_odd_number_of_passes_is_doubled_so_every_layer_is_flown_both_ways() -> None:
    scenario = scenario_with("evasive", uav={"radar_range": 4.5})  # one layer reaches floor and ceiling
    plan = _plan(scenario, "herding")
    assert len(plan.geometry.altitudes) == 1
    wp = plan.waypoints[0, : plan.count[0]]
    assert np.isclose(wp[plan.wrap_to[0] - 1], wp[-1]).all()  # the loop closes on its first lane point
    ys = wp[plan.wrap_to[0] - 1:, 1]
    assert ys.min() == pytest.approx(0.2) and ys.max() == pytest.approx(39.8)


def test_survivors_plan_the_herding_lanes_over_wider_strips() -> None:
    scenario = load_scenario("evasive")
    members = np.ones(scenario.n_uav, bool)
    members[[2, 5]] = False
    plan = _plan(scenario, "herding", members=members)
    assert plan.geometry.lane_half_width == pytest.approx(40.0 / 6 / 2 / plan.geometry.n_lanes)
    reach = _lane_distance(_whole_space_grid(scenario), plan, members)
    assert reach.max() <= scenario.uav.radar_range + 1e-9


@pytest.mark.parametrize("controller", [HerdingSweep, DriftSweep, PooledSweep])
def test_a_north_only_action_set_flies_the_lawnmowers_lanes_and_says_so(
        controller: type, caplog: pytest.LogCaptureFixture) -> None:
    scenario = load_scenario("paper")  # paper5: no move south
    action_set = action_set_for(scenario.uav.action_set)
    pattern = controller().pattern
    with pytest.raises(ValueError, match=f"the {pattern} sweep flies lanes north and south.*cannot fly south"):
        choose_whole_space_geometry(scenario, action_set, pattern=pattern)
    assert np.array_equal(_plan(scenario, pattern).waypoints, _plan(scenario, "coverage").waypoints)
    with caplog.at_level(logging.WARNING):
        summary = evaluate(scenario, controller, 8, 0, n_envs=4).summary  # two batches, one warning
    assert caplog.text.count("cannot fly south") == 1
    caplog.clear()
    with caplog.at_level(logging.WARNING):
        agent = LaneSweepPolicy(scenario, 0, pattern=pattern)  # the deployed agent says so too
    assert "cannot fly south" in caplog.text
    assert np.array_equal(agent.waypoints, _plan(scenario, "coverage").waypoints[0, : agent.waypoints.shape[0]])
    assert summary["success_rate"] == evaluate(scenario, Lawnmower, 8, 0).summary["success_rate"]


def test_bad_radars_and_patterns_are_refused_by_name() -> None:
    with pytest.raises(ValueError, match=r"radar_range 0\.2 cannot reach"):  # no further than the lane ends' step
        _plan(scenario_with("evasive", uav={"radar_range": 0.2}), "herding")
    with pytest.raises(ValueError, match="unknown sweep pattern 'spiral'"):
        _plan(load_scenario("evasive"), "spiral")
    with pytest.raises(ValueError, match="unknown sweep pattern"):
        Lawnmower(pattern="spiral")


def test_it_finds_every_fleeing_target_far_more_often_than_the_lawnmower() -> None:
    scenario = load_scenario("evasive")
    herding = evaluate(scenario, HerdingSweep, 64, 0).summary
    lawnmower = evaluate(scenario, Lawnmower, 64, 0).summary
    assert herding["collisions_per_episode"] == 0.0 and herding["border_crossings_per_episode"] == 0.0
    assert herding["success_rate"] >= lawnmower["success_rate"] + 0.15, (herding, lawnmower)
    assert herding["mean_targets_found"] > lawnmower["mean_targets_found"]


def test_the_deployed_agent_flies_the_same_lanes() -> None:
    scenario = load_scenario("evasive")
    plan = _plan(scenario, "herding")
    for uav in (0, 7):
        agent = LaneSweepPolicy(scenario, uav, pattern="herding")
        assert np.array_equal(agent.waypoints, plan.waypoints[uav, : plan.count[uav]])
        assert agent.wrap_to == plan.wrap_to[uav]


def _cross_section_share(scenario: Scenario, plan, y: float) -> float:
    """Share of the cross-section (x, z) at ``y`` within radar range of the members' lane passes
    (the legs along y) at the first layer each flies."""
    size = np.asarray(scenario.space.size, float)
    xs, zs = np.meshgrid(np.linspace(0, size[0], 401), np.linspace(0, size[2], 61), indexing="ij")
    covered = np.zeros(xs.shape, bool)
    for u in range(plan.waypoints.shape[0]):
        wp = plan.waypoints[u, : int(plan.count[u])]
        lane = next(b for a, b in itertools.pairwise(wp) if abs(b[1] - a[1]) > size[1] / 2)
        covered |= (xs - lane[0]) ** 2 + (zs - lane[2]) ** 2 <= scenario.uav.radar_range ** 2
    return float(covered.mean())


def test_drift_passes_cover_each_lanes_column_and_more_of_the_cross_section() -> None:
    scenario = load_scenario("moving-targets")
    plan = _plan(scenario, "drift")
    assert plan.geometry.altitudes == (3.0,) and plan.geometry.n_lanes == 1
    for u in range(scenario.n_uav):
        wp = plan.waypoints[u, : plan.count[u]]
        lanes = [(a, b) for a, b in itertools.pairwise(wp) if abs(b[1] - a[1]) > 30.0]
        assert len(lanes) >= 2 and {round(float(a[2]), 6) for a, _ in lanes} == {3.0}
        column = np.array([[lanes[0][0][0], 20.0, z] for z in np.linspace(0.0, 6.0, 13)])
        assert _lane_distance(column, plan).max() <= scenario.uav.radar_range
    drift, coverage = (_cross_section_share(scenario, _plan(scenario, p), 20.0) for p in ("drift", "coverage"))
    assert drift > 0.85 and coverage < 0.75, (drift, coverage)


def test_the_drift_sweep_finds_wandering_targets_sooner_than_the_lawnmower() -> None:
    scenario = load_scenario("moving-targets")
    drift = evaluate(scenario, DriftSweep, 64, 0).summary
    lawnmower = evaluate(scenario, Lawnmower, 64, 0).summary
    assert drift["collisions_per_episode"] == 0.0 and drift["border_crossings_per_episode"] == 0.0
    assert drift["success_rate"] >= lawnmower["success_rate"]
    assert drift["mean_steps_to_find_all"] < 0.9 * lawnmower["mean_steps_to_find_all"], (drift, lawnmower)


def test_lanes_are_dealt_in_contiguous_runs_differing_by_at_most_one() -> None:
    for n_lanes, n in [(12, 8), (8, 8), (5, 3), (3, 5), (31, 32)]:
        runs = dealt_lanes(n_lanes, n)
        assert len(runs) == n and [j for r in runs for j in r] == list(range(n_lanes))
        sizes = [len(r) for r in runs]
        assert max(sizes) - min(sizes) <= 1
    assert [len(r) for r in dealt_lanes(12, 8)] == [1, 2, 1, 2, 1, 2, 1, 2]


@pytest.mark.parametrize("name", ["large", "attrition", "moving-targets", "paper-random"])
def test_the_pooled_layout_covers_the_region_and_never_flies_more_passes_per_uav(name: str) -> None:
    scenario = load_scenario(name)
    pooled, coverage = _plan(scenario, "pooled"), _plan(scenario, "coverage")
    lo, hi = search_region(scenario)
    points = np.random.default_rng(1).uniform(lo, hi, size=(3000, 3))
    first = dataclasses.replace(pooled, count=pooled.cycle_end)  # the first sweeps alone
    r_eff = effective_radius(scenario.uav.radar_range, scenario.uav.speed, scenario.sensing.target_detection_prob)
    assert _lane_distance(points, first).max() <= r_eff + 1e-9

    def passes(plan) -> np.ndarray:  # per UAV: legs of its first sweep longer than half the region
        out = []
        for u in range(scenario.n_uav):
            wp = plan.waypoints[u, : int(plan.cycle_end[u])]
            out.append(int((np.linalg.norm(np.diff(wp, axis=0), axis=1) > 0.5 * (hi[1] - lo[1])).sum()))
        return np.array(out)
    assert passes(pooled).max() <= passes(coverage).max()
    assert passes(pooled).sum() <= passes(coverage).sum()
    if name in ("large", "attrition"):  # 12 lanes at one layer instead of 8 at two
        assert (pooled.geometry.n_lanes, pooled.geometry.altitudes) == (12, (3.0,))
        assert passes(pooled).sum() == 12 < passes(coverage).sum() == 16


def test_the_deployed_agent_flies_the_pooled_lanes() -> None:
    scenario = load_scenario("attrition")
    plan = _plan(scenario, "pooled")
    for uav in (0, 1, 5):
        agent = LaneSweepPolicy(scenario, uav, pattern="pooled")
        assert np.array_equal(agent.waypoints, plan.waypoints[uav, : int(plan.count[uav])])


def test_the_pooled_layout_gives_every_uav_a_lane_in_a_large_team() -> None:
    scenario = load_scenario("large", n_uav=32)
    plan = _plan(scenario, "pooled")
    assert plan.geometry.n_lanes >= 32
    assert (plan.count > 1).all()  # nobody's plan is to wait at its start
