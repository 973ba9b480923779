"""Fixtures for the policy tests: a tiny scenario that trains in seconds."""

from __future__ import annotations

from pathlib import Path

import pytest

from sim.scenario import load_scenario

TINY_TOML = """
name = "tiny"
description = "6x6x3, two UAVs, two targets straight north, one static obstacle"
layout = "fixed"

[space]
size = [6.0, 6.0, 3.0]
meters_per_unit = 10.0
step_s = 0.5
cell_size = 1.0

[home]
lat_deg = 47.397742
lon_deg = 8.545594
alt_m = 488.0

[uav]
starts = [[1.5, 0.5, 1.5], [4.5, 0.5, 1.5]]
speed = 0.3
action_set = "paper5"
radar_range = 1.0
avoid_distance = 0.2
separation = 0.2

[episode]
time_limit_steps = 30
max_steps = 40

[reward]
r0 = 100.0
r1 = 1000.0
r2 = -1.0
r3 = -10.0
r4 = -100.0
r5 = -100.0
r6 = -10.0
delta = [0.4, 0.2, 0.1, 0.2, 0.1]

[training]
epsilon = 0.5
gamma = 0.99

[[obstacles]]
position = [3.0, 3.0, 1.5]
radius = 0.4

[[targets]]
position = [1.5, 5.5, 1.5]

[[targets]]
position = [4.5, 5.5, 1.5]
"""


@pytest.fixture(scope="session")
def tiny_scenario_path(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("scenarios") / "tiny.toml"
    path.write_text(TINY_TOML, encoding="utf-8")
    return path


@pytest.fixture(scope="session")
def tiny_scenario(tiny_scenario_path):
    return load_scenario(tiny_scenario_path)


@pytest.fixture(autouse=True)
def _one_torch_thread():
    """Small networks on a shared 2-core machine run fastest on one thread."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
