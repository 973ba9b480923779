"""The server's world truth moves evasive targets away from the vehicles that fly near them, as the
env does (:mod:`sim.evasion`): the fleet tells the world where its vehicles are every tick."""

from __future__ import annotations

import numpy as np

from sim.geo import world_to_ned_m
from sim.scenario import load_scenario
from sitl_bridge.sitl.world_truth import ScenarioWorld


def _world_with_a_uav_beside_target_0(flying: bool) -> tuple[ScenarioWorld, np.ndarray]:
    scenario = load_scenario("evasive")
    world = ScenarioWorld(scenario, np.random.default_rng(0))
    target = world.target_pos_world()[0]
    sense = float(world.state.target_sense_range[0, 0])
    size = np.asarray(scenario.space.size)
    toward_centre = np.sign(size / 2 - target)
    toward_centre[toward_centre == 0] = 1.0
    uav = np.clip(target + 0.5 * sense * np.array([toward_centre[0], 0.0, 0.0]), 0.0, size)
    world.observe_vehicles(world_to_ned_m(uav, scenario.space.meters_per_unit)[None], np.array([flying]))
    return world, uav


def _distance_after_steps(world: ScenarioWorld, uav: np.ndarray, steps: int) -> float:
    for _ in range(steps):
        world.advance(world.step_s)
    return float(np.linalg.norm(world.target_pos_world()[0] - uav))


def test_an_evasive_target_flees_a_flying_vehicle() -> None:
    world, uav = _world_with_a_uav_beside_target_0(flying=True)
    before = float(np.linalg.norm(world.target_pos_world()[0] - uav))
    assert _distance_after_steps(world, uav, 6) > before + 0.1


def test_a_vehicle_on_the_ground_is_not_fled() -> None:
    fled, uav = _world_with_a_uav_beside_target_0(flying=True)
    grounded, _ = _world_with_a_uav_beside_target_0(flying=False)
    assert _distance_after_steps(fled, uav, 6) > _distance_after_steps(grounded, uav, 6)
