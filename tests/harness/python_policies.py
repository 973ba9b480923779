"""Python policies for ``--policy python:tests.harness.python_policies:<factory>`` tests: one
that works (with a one-number memory), and one for every way a foreign policy can go wrong."""

from __future__ import annotations

import time

import numpy as np

from policy.runtime.contract import PolicyContract
from policy.runtime.loading import scenario_contract

#: Observation size of the shipped scenarios (layout 3).
OBS_DIM = 105


class CountingPolicy:
    """Always action ``action``; its state counts its decisions (state_dim 1)."""

    def __init__(self, contract: PolicyContract, action: int = 0) -> None:
        self.contract = contract
        self.action = action

    def act(self, obs, state, *, agent_index, greedy=True, rng=None):
        return np.int64(self.action), state + 1.0


def make_counting(scenario):
    """Fits ``scenario``; recommends sampled (so the agent's default mode follows it)."""
    base = scenario_contract(scenario)
    return CountingPolicy(PolicyContract(**{**vars(base), "state_dim": 1, "recommended_mode": "sampled"}))


class _Raising(CountingPolicy):
    def act(self, obs, state, *, agent_index, greedy=True, rng=None):
        raise RuntimeError("policy exploded")


class _Slow(CountingPolicy):
    def act(self, obs, state, *, agent_index, greedy=True, rng=None):
        time.sleep(0.05)
        return super().act(obs, state, agent_index=agent_index, greedy=greedy, rng=rng)


class _BadAction(CountingPolicy):
    def act(self, obs, state, *, agent_index, greedy=True, rng=None):
        return np.int64(99), state


class _NanState(CountingPolicy):
    def act(self, obs, state, *, agent_index, greedy=True, rng=None):
        return np.int64(0), state * np.nan


def make_raising_act(scenario):
    return _Raising(make_counting(scenario).contract)


def make_slow(scenario):
    return _Slow(make_counting(scenario).contract)


def make_bad_action(scenario):
    return _BadAction(make_counting(scenario).contract)


def make_nan_state(scenario):
    return _NanState(make_counting(scenario).contract)


def make_wrong_obs_dim():
    return CountingPolicy(PolicyContract(layout_version=3, obs_dim=OBS_DIM - 1, action_set="paper5", n_actions=5))


def factory_that_raises():
    raise RuntimeError("no weights here")


def factory_of_wrong_type():
    return 42


not_callable = 7
