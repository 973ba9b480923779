"""The shipped scenarios of the trained policies (paper, paper-random, large) behave exactly as
when those policies were trained: their sha256 (which the shipped artifacts check) and a digest
of 700 seeded steps of three worlds (observations, rewards, ends, positions, finds, episode
metrics) recorded before the dynamic worlds of issue 12 were added.

The digests hold numpy's floating-point results (numpy 2.x on x86-64, where they were recorded):
if a numpy upgrade changes them, check tests/sim/test_compiled_env.py and the policies' figures
before recording new ones.
"""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from sim.env import SearchEnv
from sim.scenario import load_scenario

SHA256 = {
    "paper": "80f3c2ebab0cabb42f635ade6bdf2458e1b325ab746f863044768987a81c003f",
    "paper-random": "c5d06ebe05cfc8d9c683a4bd265ba1eca395730ccc1f7e35c63378c84086c991",
    "large": "50da7c8cd733954262f7fe3231b419e1125fa7326b77b80f6fc1ae87fc2b5806",
}
TRAJECTORY = {"paper": "d8ae09fdd9916905", "paper-random": "0b0469fa4740f60d", "large": "45612cc40d80c122"}


def _trajectory_digest(name: str, steps: int, seed: int, backend: str) -> str:
    env = SearchEnv(load_scenario(name), n_envs=3, seed=seed, backend=backend)
    digest = hashlib.sha256()
    digest.update(env.reset().tobytes())
    rng = np.random.default_rng(seed + 1)
    for _ in range(steps):
        actions = rng.integers(0, env.action_set.n, size=(env.n_envs, env.n_uav))
        obs, reward, terminated, truncated, info = env.step(actions)
        for array in (obs, reward, terminated, truncated, env.state.uav_pos, env.state.target_pos,
                      env.state.target_found):
            digest.update(np.ascontiguousarray(array).tobytes())
        for key in sorted(info.get("episode", {})):
            digest.update(np.asarray(info["episode"][key]).tobytes())
    return digest.hexdigest()[:16]


@pytest.mark.parametrize("name", sorted(SHA256))
def test_shipped_scenarios_keep_their_sha256(name: str) -> None:
    assert load_scenario(name).sha256 == SHA256[name]


@pytest.mark.parametrize("name", sorted(TRAJECTORY))
def test_shipped_scenarios_step_as_before(name: str) -> None:
    assert _trajectory_digest(name, 700, 0, "numpy") == TRAJECTORY[name]
