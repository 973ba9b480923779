"""Every reward term of equations 10-19 against hand-computed values."""

from __future__ import annotations

import math

import numpy as np

from sim.reward import combine, reward_terms
from sim.scenario import load_scenario
from sim.world import StepEvents


def _events(**over: np.ndarray) -> StepEvents:
    base = dict(
        moved=np.array([[True, False]]), reflex=np.array([[False, False]]),
        collided=np.array([[False, False]]), border=np.array([[False, False]]),
        visit_count=np.array([[0, 3]]), newly_found=np.zeros((1, 2, 3), bool),
        new_targets=np.array([[0, 0]]), all_found_now=np.array([False]),
        displacement=np.zeros((1, 2, 3)),
    )
    base.update(over)
    return StepEvents(**base)


PAPER = load_scenario("paper")
R = PAPER.reward
ACTIVE = np.ones((1, 2), bool)


def test_exploration_and_move_cost() -> None:
    terms = reward_terms(R, _events(), np.array([1]), 100, ACTIVE)
    assert np.allclose(terms.r_s, [[-math.log(1.0), -math.log(4.0)]])
    assert np.allclose(terms.r_c, [[-1.0, 0.0]])
    total = combine(R, terms)
    assert np.allclose(total, [[0.1 * -1.0, 0.2 * -math.log(4.0)]])


def test_target_discovery_and_all_found_bonus() -> None:
    ev = _events(new_targets=np.array([[2, 0]]), all_found_now=np.array([True]))
    terms = reward_terms(R, ev, np.array([5]), 100, ACTIVE)
    assert np.allclose(terms.r_f, [[2 * 100 + 1000, 1000]])
    total = combine(R, terms)
    expected0 = 0.4 * 1200 + 0.2 * 0.0 + 0.1 * -1.0
    assert math.isclose(total[0, 0], expected0)


def test_avoidance_collision_border_and_time_limit() -> None:
    ev = _events(reflex=np.array([[True, False]]), collided=np.array([[True, False]]),
                 border=np.array([[False, True]]), moved=np.array([[True, False]]))
    terms = reward_terms(R, ev, np.array([101]), 100, ACTIVE)
    assert np.allclose(terms.r_c, [[-1 - 10 - 100, 0.0]])
    assert np.allclose(terms.r_o, [[0.0, -100.0]])
    assert np.allclose(terms.r_T, [[-10.0, -10.0]])
    not_late = reward_terms(R, ev, np.array([100]), 100, ACTIVE)
    assert np.allclose(not_late.r_T, 0.0)
    total = combine(R, terms)
    assert math.isclose(total[0, 1], 0.2 * -math.log(4.0) + 0.2 * -100 + 0.1 * -10)


def test_ablation_drops_avoidance_and_collision_terms() -> None:
    ev = _events(reflex=np.array([[True, False]]), collided=np.array([[True, False]]))
    terms = reward_terms(R, ev, np.array([1]), 100, ACTIVE, ablate_avoidance=True)
    assert np.allclose(terms.r_c, [[-1.0, 0.0]])


def test_crashed_uav_earns_nothing() -> None:
    ev = _events(new_targets=np.array([[1, 1]]))
    terms = reward_terms(R, ev, np.array([1]), 100, np.array([[True, False]]))
    total = combine(R, terms)
    assert total[0, 1] == 0.0 and total[0, 0] != 0.0
