"""Hand-made advised policy artifacts for the tests (policy.advice)."""

from __future__ import annotations

import numpy as np

from policy.runtime.artifact import save_artifact
from policy.runtime.spec import NetworkSpec
from sim.actions import action_set_for
from sim.observation import observation_layout


def save_copying_policy(path, scenario, advisor: str = "lawnmower"):
    """An advised artifact whose greedy action is its advice, whatever the observation: one
    hidden layer reads the advice part only (the policy flies exactly as its advisor does)."""
    action_set = action_set_for(scenario.uav.action_set)
    n = action_set.n
    base = observation_layout(scenario).dim
    spec = NetworkSpec(obs_dim=base + n, n_agents=scenario.n_uav, n_actions=n, hidden=(n,), agent_index=False)
    first = np.zeros((1, base + n, n), np.float32)
    first[0, base:, :] = 4.0 * np.eye(n)
    weights = {"layer0.weight": first, "layer0.bias": np.zeros((1, n), np.float32),
               "layer1.weight": 10.0 * np.eye(n, dtype=np.float32)[None], "layer1.bias": np.zeros((1, n), np.float32)}
    return save_artifact(path, spec=spec, weights=weights, obs_mean=np.zeros(base + n), obs_std=np.ones(base + n),
                         obs_clip=10.0, layout_version=observation_layout(scenario).version, obs_names=None,
                         action_set=action_set, scenario_name=scenario.name, scenario_sha256=scenario.sha256,
                         training={"algo": "hand-made"}, advisor=advisor)
