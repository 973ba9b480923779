"""Attrition (issue 12): planned UAV failures inside the window and seeded; a failed UAV never
moves again, is neither a collision nor a searcher nor a peer; the shipped `attrition` scenario
and its bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sim.attrition import NO_FAILURE, draw_failure_steps
from sim.env import SearchEnv
from sim.scenario import Scenario, ScenarioError, load_scenario, scenario_text
from tests.conftest import scenario_with


def test_each_world_plans_k_failures_inside_the_window_and_the_plan_is_seeded() -> None:
    scenario = load_scenario("attrition")
    plans = [SearchEnv(scenario, n_envs=400, seed=seed, backend="numpy") for seed in (5, 5, 6)]
    for env in plans:
        env.reset()
    plan = plans[0].state.uav_failure_step
    assert plan.dtype == np.int32 and plan.shape == (400, 8)
    assert np.all((plan != NO_FAILURE).sum(axis=1) == 2)
    first, last = scenario.attrition.window_steps(scenario.episode.time_limit_steps)
    assert (first, last) == (100, 300)
    planned = plan[plan != NO_FAILURE]
    assert planned.min() >= first and planned.max() <= last
    assert planned.min() < 120 and planned.max() > 280  # the whole window is used
    assert np.array_equal(plan, plans[1].state.uav_failure_step)
    assert not np.array_equal(plan, plans[2].state.uav_failure_step)
    share = (plan != NO_FAILURE).mean(axis=0)  # each UAV fails in k / U = 25 % of the worlds
    assert np.all(np.abs(share - 0.25) < 0.08)


def test_a_failure_range_draws_every_count_equally_and_keeps_the_fixed_count_stream() -> None:
    """``n_failures_max``: each world draws its count in [n_failures, n_failures_max]; without it
    the draws (and so every shipped attrition episode) are as before."""
    scenario = scenario_with("large", attrition={"n_failures": 1, "n_failures_max": 5, "window_frac": [0.0, 0.1]})
    plan = draw_failure_steps(scenario, 3000, np.random.default_rng(3))
    counts = (plan != NO_FAILURE).sum(axis=1)
    assert counts.min() == 1 and counts.max() == 5
    assert np.all(np.abs(np.bincount(counts, minlength=6)[1:] / 3000 - 0.2) < 0.03)
    planned = plan[plan != NO_FAILURE]
    assert planned.min() == 0 and planned.max() == 50
    assert np.array_equal(plan, draw_failure_steps(scenario, 3000, np.random.default_rng(3)))
    fixed = scenario_with("large", attrition={"n_failures": 2, "window_frac": [0.2, 0.6]})
    assert np.array_equal(draw_failure_steps(fixed, 50, np.random.default_rng(4)),
                          _fixed_count_reference(fixed, 50, np.random.default_rng(4)))
    ranged = scenario_with("large", attrition={"n_failures": 2, "n_failures_max": 2, "window_frac": [0.2, 0.6]})
    assert ranged.sha256 != fixed.sha256  # the key is part of what the scenario means


def _fixed_count_reference(scenario: Scenario, n_worlds: int, rng: np.random.Generator) -> np.ndarray:
    """The draw as it was before ``n_failures_max`` existed (issue 12)."""
    plan = np.full((n_worlds, scenario.n_uav), NO_FAILURE, np.int32)
    k = scenario.attrition.n_failures
    who = np.argsort(rng.random((n_worlds, scenario.n_uav)), axis=1, kind="stable")[:, :k]
    first, last = scenario.attrition.window_steps(scenario.episode.time_limit_steps)
    np.put_along_axis(plan, who, rng.integers(first, last + 1, size=(n_worlds, k)).astype(np.int32), axis=1)
    return plan


def test_large_teams_flies_every_team_size_from_4_to_16_from_the_first_step() -> None:
    scenario, large = load_scenario("large-teams"), load_scenario("large")
    assert scenario.space == large.space and scenario.random_layout == large.random_layout
    assert scenario.uav.starts == load_scenario("large-16uav").uav.starts
    env = SearchEnv(scenario, n_envs=600, seed=0, backend="numpy")
    env.reset()
    _, _, _, _, info = env.step(np.full((600, 16), 6))  # hover
    sizes = info["active"].sum(axis=1)
    assert sizes.min() == 4 and sizes.max() == 16 and len(np.unique(sizes)) == 13
    assert np.array_equal(info["failed"].sum(axis=1), 16 - sizes)  # the absent failed before flying


def test_no_attrition_draws_nothing() -> None:
    rng = np.random.default_rng(0)
    state = rng.bit_generator.state
    plan = draw_failure_steps(load_scenario("large"), 3, rng)
    assert np.all(plan == NO_FAILURE) and rng.bit_generator.state == state


def test_a_failed_uav_never_moves_again_and_is_never_a_collision() -> None:
    scenario = load_scenario("attrition")
    env = SearchEnv(scenario, n_envs=3, seed=2, backend="numpy")
    env.reset()
    rng = np.random.default_rng(0)
    failures = 0
    for _ in range(900):
        plan, steps = env.state.uav_failure_step.copy(), env.state.step.copy()
        pos_before, flying = env.state.uav_pos.copy(), env.state.uav_active.copy()
        _, _, terminated, truncated, info = env.step(rng.integers(0, 7, size=(3, 8)))
        events = env.last_events
        assert np.array_equal(events.failed, (plan == steps[:, None]) & flying)  # on time, if still flying
        assert not (events.failed & events.collided).any() and not (events.failed & events.moved).any()
        assert not (info["active"] & info["failed"]).any()
        kept = ~(terminated | truncated)
        down = info["failed"][kept]
        assert np.array_equal(env.state.uav_pos[kept][down], pos_before[kept][down])  # landed in place
        assert not (events.collided[kept] & down).any()
        failures += int(events.failed.sum())
    assert failures >= 6


def _two_uavs(**attrition: object):
    return scenario_with("paper", uav={"starts": [[5.0, 5.0, 1.5], [5.6, 5.0, 1.5]], "peer_reflex": False,
                                       "action_set": "axis6+hover"},
                         obstacles=[{"position": [5.0, 6.0, 1.5], "radius": 0.4}],
                         attrition={"n_failures": 1, "window_frac": [0.0, 0.0], **attrition})


def test_peers_collisions_and_radar_ignore_a_failed_uav() -> None:
    env = SearchEnv(_two_uavs(), seed=0, backend="numpy")
    env.reset()
    env.state.uav_failure_step[0] = [0, NO_FAILURE]  # UAV 0 fails at the first step
    west, hover = 1, 6
    for t in range(4):  # UAV 1 flies through where UAV 0 landed
        obs, _, terminated, _, info = env.step(np.array([[west, west]]))
        assert info["failed"][0].tolist() == [True, False] and not terminated[0]
        assert env.last_events.failed[0].tolist() == [t == 0, False]
        assert not env.last_events.collided.any() and env.state.uav_active[0].tolist() == [False, True]
        assert np.array_equal(env.state.uav_pos[0, 0], [5.0, 5.0, 1.5])
    assert env.state.uav_pos[0, 1, 0] == pytest.approx(4.8)
    peers, obstacles = env.layout.slice("peers"), env.layout.slice("obstacles")
    assert not obs[0, 1, peers].any()  # UAV 0 is no peer of UAV 1
    assert not obs[0, 0, obstacles].any() and obs[0, 1, obstacles][7] == 1.0  # the failed radar is off
    env.step(np.array([[hover, hover]]))
    assert env.state.uav_failed[0].tolist() == [True, False]


def test_the_survivors_succeed_alone() -> None:
    """Two of four UAVs fail before the first step; the other two fly north over both targets:
    a success without collisions."""
    targets = [{"position": [4.5, 13.0, 2.0]}, {"position": [8.0, 13.0, 2.0]}]
    scenario = scenario_with("paper", obstacles=[], targets=targets, attrition={"n_failures": 2})
    env = SearchEnv(scenario, seed=1, backend="numpy")
    env.reset()
    env.state.uav_failure_step[0] = [0, NO_FAILURE, NO_FAILURE, 0]
    for _ in range(100):
        _, _, terminated, _, info = env.step(np.zeros((1, 4), np.int64))  # paper5 action 0: +Y
        if terminated[0]:
            break
    assert terminated[0] and info["failed"][0].tolist() == [True, False, False, True]
    episode = info["episode"]
    assert episode["success"][0] and episode["targets_found"][0] == 2 and episode["collisions"][0] == 0


def test_attrition_scenario_is_large_with_two_failures() -> None:
    large, attrition = load_scenario("attrition"), load_scenario("large")
    assert large.space == attrition.space and large.uav == attrition.uav
    assert load_scenario("attrition").attrition.n_failures == 2
    assert load_scenario("attrition").attrition.window_frac == (0.2, 0.6)


def _modified(tmp_path: Path, old: str, new: str) -> Path:
    text, _ = scenario_text("attrition")
    assert old in text, old
    path = tmp_path / "bad.toml"
    path.write_text(text.replace(old, new, 1))
    return path


K, WINDOW = "n_failures = 2", "window_frac = [0.2, 0.6]"


@pytest.mark.parametrize(("old", "new", "key"), [
    (K, "n_failures = 8", "attrition.n_failures"),
    (K, "n_failures = -1", "attrition.n_failures"),
    (K, "n_failures = 1.5", "attrition.n_failures"),
    (WINDOW, "window_frac = [0.2, 1.2]", "attrition.window_frac"),
    (WINDOW, "window_frac = [-0.1, 0.6]", "attrition.window_frac"),
    (WINDOW, "window_frac = [0.6, 0.2]", "attrition.window_frac"),
    (WINDOW, "window_frac = [0.2]", "attrition.window_frac"),
    (WINDOW, "window_frac = [0.2011, 0.2019]", "attrition.window_frac"),  # no whole step of T = 500
    (WINDOW, WINDOW + "\nwhen = 3", "attrition.when"),
    (K, K + "\nn_failures_max = 1", "attrition.n_failures_max"),  # below n_failures
    (K, K + "\nn_failures_max = 8", "attrition.n_failures_max"),  # nobody left to search
    (K, K + "\nn_failures_max = 2.5", "attrition.n_failures_max"),
])
def test_bad_attrition_values_name_the_file_and_key(tmp_path: Path, old: str, new: str, key: str) -> None:
    path = _modified(tmp_path, old, new)
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    assert f"'{key}'" in str(err.value) and str(path) in str(err.value)
