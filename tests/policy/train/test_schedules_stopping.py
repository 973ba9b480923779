import itertools
import math

import numpy as np
import pytest

from policy.train.schedules import EpsilonSchedule
from policy.train.stopping import VarianceStoppingRule


def test_epsilon_starts_at_paper_value_and_decays_to_floor():
    s = EpsilonSchedule(start=0.5, end=0.05, decay_episodes=100)
    assert s.value(0) == pytest.approx(0.5)
    assert s.value(100) == pytest.approx(0.05 + 0.45 * math.exp(-1))
    assert s.value(10_000) == pytest.approx(0.05, abs=1e-12)
    values = [s.value(e) for e in range(0, 1000, 10)]
    assert all(a > b for a, b in itertools.pairwise(values))


def test_epsilon_linear_and_constant_and_bad_values():
    lin = EpsilonSchedule(start=0.5, end=0.1, decay_episodes=40, kind="linear")
    assert lin.value(20) == pytest.approx(0.3)
    assert lin.value(400) == pytest.approx(0.1)
    assert EpsilonSchedule(kind="constant").value(10**6) == 0.5
    with pytest.raises(ValueError, match="kind"):
        EpsilonSchedule(kind="cosine")
    with pytest.raises(ValueError, match="episode"):
        lin.value(-1)


def test_stopping_rule_fires_only_when_block_means_settle():
    rule = VarianceStoppingRule(block_episodes=10, window=3, threshold=0.5)
    rng = np.random.default_rng(0)
    # blocks with means 0, 10, 20: large variance, never fires
    for mean in (0.0, 10.0, 20.0):
        assert not rule.update(mean + rng.normal(0, 1, size=10) * 0)
    assert rule.variance() == pytest.approx(np.var([0, 10, 20]))
    # three blocks averaging 30, 30.5, 30.2: variance < 0.5
    assert not rule.update(np.full(10, 30.0))
    assert not rule.update(np.full(10, 30.5))
    assert not rule.update(np.full(9, 30.2))   # the block is not complete yet
    assert rule.update([30.2])
    assert rule.variance() < 0.5


def test_stopping_rule_state_round_trip():
    rule = VarianceStoppingRule(block_episodes=4, window=2, threshold=1e-9)
    rule.update([1.0, 2.0, 3.0, 4.0, 5.0])
    other = VarianceStoppingRule(block_episodes=4, window=2, threshold=1e-9)
    other.load_state_dict(rule.state_dict())
    assert not other.update([5.0, 5.0, 5.0])
    assert other.variance() == pytest.approx(np.var([2.5, 5.0]))
