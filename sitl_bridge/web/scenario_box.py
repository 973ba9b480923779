"""The scenario's search box in local metres, as the page and the terminal view draw it."""

from __future__ import annotations


def scenario_box_m(scenario_name: str | None) -> tuple[float, float, float] | None:
    """(east, north, up) metres of the scenario's box (``space.size`` x ``meters_per_unit``;
    world x is east, y north, z up), or None when no scenario is named. Raises ValueError
    for an unknown scenario."""
    if scenario_name is None:
        return None
    from sim.scenario import load_scenario

    space = load_scenario(scenario_name).space
    sx, sy, sz = space.size
    mpu = space.meters_per_unit
    return float(sx * mpu), float(sy * mpu), float(sz * mpu)
