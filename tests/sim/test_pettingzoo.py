"""The PettingZoo wrapper: PettingZoo's own API and seed tests, crashes, episode ends, errors."""

from __future__ import annotations

import ast
import math
from pathlib import Path

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

from sim.pettingzoo_env import SearchParallelEnv
from tests.conftest import scenario_with

ALWAYS_DETECT = {"target_detection_prob": 1.0}


@pytest.mark.parametrize("scenario", ["paper", "large", "continuous"])
def test_pettingzoo_parallel_api_test(scenario: str) -> None:
    env = SearchParallelEnv(scenario_with("paper", uav={"action_set": "continuous"})
                            if scenario == "continuous" else scenario)
    parallel_api_test(env, num_cycles=400)


def test_pettingzoo_parallel_seed_test() -> None:
    parallel_seed_test(lambda: SearchParallelEnv("paper"), num_cycles=200)


def _episode(seed: int, action_seed: int = 0) -> list[tuple]:
    env = SearchParallelEnv("paper-random")
    obs, _ = env.reset(seed=seed)
    for i, agent in enumerate(env.possible_agents):
        env.action_space(agent).seed(action_seed + i)
    state = env.search_env.state
    trace = [(dict(obs), state.target_pos.copy(), state.obstacle_pos.copy())]
    while env.agents:
        actions = {a: env.action_space(a).sample() for a in env.agents}
        trace.append(env.step(actions))
    return trace


def _same(a: object, b: object) -> bool:
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (tuple, list)) and isinstance(b, (tuple, list)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, np.ndarray):
        return isinstance(b, np.ndarray) and a.dtype == b.dtype and np.array_equal(a, b)
    return type(a) is type(b) and a == b


def test_whole_episodes_repeat_exactly_for_a_seed_and_differ_between_seeds() -> None:
    first, again, other = _episode(3), _episode(3), _episode(4)
    assert len(first) > 2 and _same(first, again)
    assert not _same(first, other)


def test_a_crashed_uav_is_terminated_and_removed_the_others_fly_on() -> None:
    # UAV 0 starts inside an obstacle: whichever way it flies (the reflex reverses it) it crashes.
    scenario = scenario_with("paper", uav={"starts": [[5.0, 5.0, 1.3], [10.0, 2.0, 1.0]]},
                             obstacles=[{"position": [5.0, 5.0, 1.6], "radius": 0.5}])
    env = SearchParallelEnv(scenario)
    env.reset(seed=0)
    obs, rew, term, trunc, info = env.step({"uav_0": 1, "uav_1": 1})
    assert term == {"uav_0": True, "uav_1": False} and trunc == {"uav_0": False, "uav_1": False}
    assert info["uav_0"]["crashed"] and not info["uav_1"]["crashed"]
    # delta3 * (r2 + r3 + r4) for the reversed, crashing move; delta3 * r2 for a plain move.
    assert np.isclose(rew["uav_0"], 0.1 * (-1 - 10 - 100)) and np.isclose(rew["uav_1"], 0.1 * -1)
    assert env.agents == ["uav_1"]
    obs, *_ = env.step({"uav_1": 1})
    assert set(obs) == {"uav_1"} and obs["uav_1"].shape == (105,) and obs["uav_1"].dtype == np.float32


def test_finding_every_target_terminates_all_with_the_episode_metrics() -> None:
    env = SearchParallelEnv(scenario_with("paper", sensing=ALWAYS_DETECT))
    env.reset(seed=0)
    steps = 0
    while env.agents:
        _, _, term, trunc, info = env.step(dict.fromkeys(env.agents, 0))  # +Y: the targets lie north
        steps += 1
    assert all(term.values()) and not any(trunc.values())
    episode = info["uav_0"]["episode"]
    assert episode["success"] is True and episode["targets_found"] == 3 and episode["steps"] == steps
    assert isinstance(episode["coverage"], float)


def test_max_steps_truncates_every_live_agent() -> None:
    env = SearchParallelEnv(scenario_with("paper", episode={"time_limit_steps": 3, "max_steps": 4}))
    env.reset(seed=1)
    for _ in range(4):
        _, _, term, trunc, info = env.step(dict.fromkeys(env.agents, 2))  # -X, away from every target
    assert env.agents == [] and all(trunc.values()) and not any(term.values())
    assert info["uav_3"]["episode"]["steps_to_find_all"] is None
    assert not math.isnan(info["uav_3"]["episode"]["return"])


def test_spaces_and_bad_input_are_named() -> None:
    env = SearchParallelEnv("paper")
    assert env.possible_agents == ["uav_0", "uav_1", "uav_2", "uav_3"]
    assert env.observation_space("uav_2").shape == (105,) and env.observation_space("uav_2").dtype == np.float32
    assert env.action_space("uav_0").n == 5
    cont = SearchParallelEnv(scenario_with("paper", uav={"action_set": "continuous"}))
    assert cont.action_space("uav_1").shape == (3,)
    with pytest.raises(ValueError, match="reset"):
        env.step({})
    env.reset(seed=0)
    with pytest.raises(ValueError, match="missing \\['uav_3'\\]"):
        env.step({"uav_0": 0, "uav_1": 0, "uav_2": 0})
    with pytest.raises(ValueError, match="not live \\['uav_9'\\]"):
        env.step({"uav_0": 0, "uav_1": 0, "uav_2": 0, "uav_3": 0, "uav_9": 0})
    with pytest.raises(ValueError, match="uav_1"):
        env.step({"uav_0": 0, "uav_1": 0.5, "uav_2": 0, "uav_3": 0})
    with pytest.raises(ValueError, match="render_mode"):
        SearchParallelEnv("paper", render_mode="human")


def test_only_the_wrappers_import_pettingzoo_or_gymnasium() -> None:
    sim_dir = Path(__file__).resolve().parents[2] / "sim"
    for path in sim_dir.rglob("*.py"):
        if path.name in ("pettingzoo_env.py", "gymnasium_env.py"):
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module or ""] if isinstance(node, ast.ImportFrom) else []
            assert not any(n.split(".")[0] in {"pettingzoo", "gymnasium"} for n in names), path.name
