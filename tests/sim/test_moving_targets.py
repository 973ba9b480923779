"""Moving targets (issue 12): the random walk's step statistics, targets' speed as a fraction of
the UAV speed, found targets that keep moving, and the shipped `moving-targets` scenario."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sim.env import SearchEnv
from sim.motion import move_objects
from sim.motion_codes import MOTION_CODES
from sim.scenario import ScenarioError, load_scenario, scenario_text

WALK = MOTION_CODES["random_walk"]


def _walkers(n: int, speed: float, sigma: float, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """n random walkers in the middle of a space far too large for them to reach a wall."""
    heading = rng.standard_normal((1, n, 3))
    heading /= np.linalg.norm(heading, axis=2, keepdims=True)
    return {"pos": np.full((1, n, 3), 500.0), "vel": heading * speed, "radius": np.zeros((1, n)),
            "motion": np.full((1, n), WALK, np.int8), "speed": np.full((1, n), speed),
            "turn_sigma": np.full((1, n), sigma)}


def _step(w: dict[str, np.ndarray], rng: np.random.Generator) -> np.ndarray:
    before = w["pos"].copy()
    move_objects(w["pos"], w["vel"], w["radius"], w["motion"], w["speed"], w["turn_sigma"],
                 np.full(3, 1000.0), rng)
    return w["pos"] - before


def _cos(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return (a * b).sum(axis=-1) / (np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1))


def test_random_walk_steps_keep_the_speed_and_turn_by_about_sigma() -> None:
    rng = np.random.default_rng(0)
    sigma, speed = 0.05, 0.1
    w = _walkers(20000, speed, sigma, rng)
    heading = w["vel"].copy()
    flown = _step(w, rng)
    assert np.allclose(np.linalg.norm(flown, axis=2), speed, rtol=1e-12)
    turn = np.arccos(np.clip(_cos(heading, flown), -1.0, 1.0))
    # small sigma: the turn is sigma times a Rayleigh(1) variable (the kick across the heading)
    assert turn.mean() == pytest.approx(sigma * np.sqrt(np.pi / 2), rel=0.02)
    assert np.mean(turn ** 2) == pytest.approx(2 * sigma ** 2, rel=0.03)


def test_random_walk_heading_correlation_decays_geometrically() -> None:
    """Each turn is isotropic about the current heading, so the mean cosine between the heading
    now and n steps later is the one-step mean cosine to the power n: a correlated walk."""
    rng = np.random.default_rng(1)
    w = _walkers(20000, 0.1, 0.3, rng)
    start = w["vel"].copy()
    first = _step(w, rng)
    c1 = _cos(start, first).mean()
    for _ in range(9):
        last = _step(w, rng)
    c10 = _cos(start, last).mean()
    assert 0.9 < c1 < 0.97
    assert c10 == pytest.approx(c1 ** 10, abs=0.015)


def test_moving_targets_scenario_is_large_with_walking_targets_at_half_the_uav_speed() -> None:
    large, moving = load_scenario("large"), load_scenario("moving-targets")
    rl = moving.random_layout
    assert rl is not None and large.random_layout is not None
    assert moving.space == large.space and moving.uav == large.uav and moving.episode == large.episode
    assert rl.target_motion == "random_walk" and rl.target_speed_frac == 0.5
    assert rl.target_speed == pytest.approx(0.5 * moving.uav.speed)
    assert rl.n_targets == large.random_layout.n_targets


def test_found_targets_keep_moving_but_count_once() -> None:
    env = SearchEnv(load_scenario("moving-targets"), n_envs=2, seed=3, backend="numpy", autoreset=False)
    env.reset()
    speed = env.scenario.random_layout.target_speed
    found_seen_moving = 0
    rng = np.random.default_rng(0)
    found_before = env.state.target_found.copy()
    for _ in range(300):
        before = env.state.target_pos.copy()
        obs, _, _, _, _ = env.step(rng.integers(0, 7, size=(2, 8)))
        step = np.linalg.norm(env.state.target_pos - before, axis=2)
        assert np.all(step <= speed + 1e-12)
        assert np.all(env.state.target_found >= found_before)  # found stays found
        found_seen_moving += int((step[found_before] > 0).sum())
        found_before = env.state.target_found.copy()
        fraction = obs[:, 0, env.layout.slice("found_fraction").start]
        assert np.allclose(fraction, env.state.target_found.mean(axis=1))
    assert env.state.target_found.any() and found_seen_moving > 0


def _modified(tmp_path: Path, old: str, new: str, base: str = "moving-targets") -> Path:
    text, _ = scenario_text(base)
    assert old in text, old
    path = tmp_path / "bad.toml"
    path.write_text(text.replace(old, new, 1))
    return path


FRAC = "target_speed_frac = 0.5"


@pytest.mark.parametrize(("old", "new", "key"), [
    (FRAC, "target_speed_frac = -0.5", "random_layout.target_speed_frac"),
    (FRAC, "target_speed_frac = 0.0", "random_layout.target_speed_frac"),
    (FRAC, FRAC + "\ntarget_speed = 0.1", "random_layout.target_speed_frac"),
    (FRAC, "target_speed = 0.0", "random_layout.target_speed"),
    ("target_turn_sigma_rad = 0.3", "target_turn_sigma_rad = -1.0", "random_layout.target_turn_sigma_rad"),
    (FRAC, FRAC + "\ntarget_motion_model = 'brownian'", "random_layout.target_motion_model"),
])
def test_bad_target_speeds_name_the_file_and_key(tmp_path: Path, old: str, new: str, key: str) -> None:
    path = _modified(tmp_path, old, new)
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    assert f"'{key}'" in str(err.value) and str(path) in str(err.value)


def test_unknown_target_motion_names_the_key(tmp_path: Path) -> None:
    path = _modified(tmp_path, 'target_motion = "random_walk"', 'target_motion = "teleport"')
    with pytest.raises(ScenarioError, match=r"'random_layout.target_motion' must be one of"):
        load_scenario(path)
