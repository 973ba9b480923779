"""Shared fixtures: scenarios built from the shipped files with overrides."""

from __future__ import annotations

import copy
import sys
from collections.abc import Callable
from typing import Any

import pytest

from sim.scenario import Scenario, parse_scenario, scenario_text

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


def scenario_with(base: str = "paper", **tables: Any) -> Scenario:
    """A shipped scenario with whole keys replaced: ``scenario_with(uav={"speed": 0.5})``
    updates keys inside tables; top-level lists (``obstacles=[...]``) replace the list."""
    text, _ = scenario_text(base)
    data = tomllib.loads(text)
    for key, value in tables.items():
        if isinstance(value, dict) and isinstance(data.get(key), dict):
            data[key] = {**data[key], **copy.deepcopy(value)}
        else:
            data[key] = copy.deepcopy(value)
    return parse_scenario(data, f"test:{base}")


@pytest.fixture
def make_scenario() -> Callable[..., Scenario]:
    return scenario_with
