"""policy.controllers: a policy name becomes a deployment mode and a controller factory, the
policy loaded and checked once."""

from __future__ import annotations

import logging

import pytest

from policy.controllers import resolve_controller, resolve_deployment
from policy.policy_controller import RuntimeController
from sim.scenario import load_scenario


def test_the_recommended_mode_is_the_artifacts_and_the_policy_loads_once(caplog: pytest.LogCaptureFixture) -> None:
    scenario = load_scenario("large")  # large-teams.npz was trained on large-teams: loading it warns
    with caplog.at_level(logging.WARNING, logger="policy.runtime.artifact"):
        mode, factory = resolve_deployment("large-teams", scenario)
        controller = factory()
    assert mode == "greedy" and isinstance(controller, RuntimeController) and controller.greedy
    assert sum("trained on scenario 'large-teams'" in r.getMessage() for r in caplog.records) == 1
    mode, factory = resolve_deployment("paper-random", load_scenario("paper-random"))
    assert mode == "sampled" and not factory().greedy
    assert resolve_deployment("paper-random", load_scenario("paper-random"), mode="greedy")[0] == "greedy"
    assert resolve_deployment("lawnmower", scenario)[0] == "greedy"


def test_a_bad_mode_or_name_is_refused_naming_it() -> None:
    scenario = load_scenario("paper")
    with pytest.raises(ValueError, match="mode must be recommended or one of"):
        resolve_deployment("paper", scenario, mode="best")
    with pytest.raises(ValueError, match="unknown policy 'nope'"):
        resolve_controller("nope", scenario)
    with pytest.raises(ValueError, match=r"--policy-meta applies to \.onnx models only"):
        resolve_deployment("lawnmower", scenario, contract_fields={"obs_dim": "3"})
