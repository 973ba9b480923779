"""Limited radio (issue 12, ``[comm]``): perfect comms give today's observations bit for bit;
range, drops and delay against hand-made cases; bad input and the deaf-from-step-0 warning."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from sim.comm import comm_warnings
from sim.env import SearchEnv
from sim.scenario import Scenario, ScenarioError, load_scenario, parse_scenario, scenario_text
from tests.conftest import scenario_with

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


def _with_comm(base: str, comm: dict | None) -> Scenario:
    """The shipped scenario with its [comm] table replaced by ``comm`` (None: no table)."""
    text, _ = scenario_text(base)
    data = tomllib.loads(text)
    data.pop("comm", None)
    if comm is not None:
        data["comm"] = comm
    return parse_scenario(data, f"test:{base} with comm {comm}")


def _run_pair(base: str, steps: int, seed: int, n_envs: int = 2) -> None:
    """Step the scenario without [comm] and with a perfect one, comparing every output."""
    plain = SearchEnv(_with_comm(base, None), n_envs=n_envs, seed=seed, backend="numpy")
    radio = SearchEnv(_with_comm(base, {}), n_envs=n_envs, seed=seed, backend="numpy")
    assert radio.radio is not None and plain.radio is None
    assert np.array_equal(plain.reset(), radio.reset())
    rng = np.random.default_rng(seed)
    for t in range(steps):
        actions = rng.integers(0, plain.action_set.n, size=(n_envs, plain.n_uav))
        for part, a, b in zip(("obs", "reward", "terminated", "truncated"), plain.step(actions)[:4],
                              radio.step(actions)[:4], strict=True):
            assert np.array_equal(a, b), f"step {t}: {part}"
    assert plain.rng.bit_generator.state == radio.rng.bit_generator.state


@pytest.mark.parametrize("base", ["paper", "paper-random", "attrition"])
def test_perfect_comms_equal_the_shared_team_map_bit_for_bit(base: str) -> None:
    _run_pair(base, 700, 1)


def _pair_of_uavs(comm: dict, gap: float = 6.0):
    return scenario_with("paper", uav={"starts": [[3.0, 1.0, 2.0], [3.0 + gap, 1.0, 2.0]], "action_set": "axis6+hover",
                                       "peer_reflex": False},
                         obstacles=[], targets=[{"position": [13.0, 13.0, 1.0]}], comm=comm)


NORTH, HOVER = 2, 6


def _peer_flag(env: SearchEnv, obs: np.ndarray, uav: int) -> float:
    return float(obs[0, uav, env.layout.slice("peers")][7])


def test_out_of_range_peers_are_absent_and_their_visits_unknown() -> None:
    env = SearchEnv(_pair_of_uavs({"range": 5.0}), seed=0, backend="numpy")
    obs = env.reset()
    assert _peer_flag(env, obs, 0) == 1.0  # the plan: every start is known at a reset
    obs, *_ = env.step(np.array([[NORTH, NORTH]]))
    assert _peer_flag(env, obs, 0) == 0.0 and _peer_flag(env, obs, 1) == 0.0
    maps = env.radio.known_visits.reshape(2, -1)
    assert maps.sum(axis=1).tolist() == [1, 1] and not np.array_equal(maps[0], maps[1])  # own visits only
    assert env.state.visits.sum() == 2  # the world counts both
    near = SearchEnv(_pair_of_uavs({"range": 6.5}), seed=0, backend="numpy")
    near.reset()
    obs, *_ = near.step(np.array([[NORTH, NORTH]]))
    assert _peer_flag(near, obs, 0) == 1.0 and near.radio.known_visits.reshape(2, -1).sum(axis=1).tolist() == [2, 2]


def test_drops_lose_messages_at_the_configured_rate_and_are_seeded() -> None:
    heard = []
    for seed in (3, 3, 4):
        env = SearchEnv(_pair_of_uavs({"drop_prob": 0.3}), seed=seed, backend="numpy", autoreset=False)
        env.reset()
        flags = []
        for _ in range(1000):
            obs, *_ = env.step(np.array([[HOVER, HOVER]]))
            flags.append((_peer_flag(env, obs, 0), _peer_flag(env, obs, 1)))
        heard.append(np.array(flags))
    assert heard[0].mean() == pytest.approx(0.7, abs=0.03)
    assert np.array_equal(heard[0], heard[1]) and not np.array_equal(heard[0], heard[2])
    deaf = SearchEnv(_pair_of_uavs({"drop_prob": 1.0}), seed=0, backend="numpy")
    deaf.reset()
    obs, *_ = deaf.step(np.array([[NORTH, NORTH]]))
    assert _peer_flag(deaf, obs, 0) == 0.0 and deaf.radio.known_visits.sum() == 2


def test_delayed_messages_arrive_late_with_the_old_position_and_visit() -> None:
    env = SearchEnv(_pair_of_uavs({"delay_steps": 2}), seed=0, backend="numpy", autoreset=False)
    env.reset()
    trail, seen = [], []
    for _ in range(5):
        obs, *_ = env.step(np.array([[HOVER, NORTH]]))
        trail.append(env.state.uav_pos[0, 1].copy())
        seen.append(_peer_flag(env, obs, 0))
    assert seen == [0.0, 0.0, 1.0, 1.0, 1.0]  # nothing arrives in the first two steps
    assert np.array_equal(env.radio.peer_pos[0, 0, 1], trail[2])  # UAV 0 sees UAV 1 where it was 2 steps ago
    assert env.radio.known_visits[0].sum() == 5 + 3  # own 5 visits, UAV 1's first 3


def test_found_targets_travel_by_message() -> None:
    scenario = scenario_with("paper", uav={"starts": [[3.0, 12.0, 2.0], [11.0, 1.0, 2.0]], "action_set": "axis6+hover",
                                           "peer_reflex": False},
                             obstacles=[], targets=[{"position": [3.0, 13.0, 2.0]}, {"position": [13.0, 13.0, 1.0]}],
                             sensing={"target_detection_prob": 1.0}, comm={"range": 5.0})
    env = SearchEnv(scenario, seed=0, backend="numpy")
    env.reset()
    obs, *_ = env.step(np.array([[HOVER, HOVER]]))
    fraction = env.layout.slice("found_fraction").start
    assert env.state.target_found[0].tolist() == [True, False]
    assert obs[0, :, fraction].tolist() == [0.5, 0.0]  # UAV 1 is out of range: it does not know


def test_attrition_ships_a_limited_radio() -> None:
    comm = load_scenario("attrition").comm
    assert comm is not None and comm.range == 15.0 and comm.drop_prob == 0.1 and comm.delay_steps == 1
    assert comm_warnings(load_scenario("attrition")) == []


def test_deaf_comm_models_are_valid_but_warned() -> None:
    assert comm_warnings(load_scenario("paper")) == []
    assert comm_warnings(scenario_with("paper", comm={})) == []
    assert "deaf from step 0" in comm_warnings(scenario_with("paper", comm={"drop_prob": 1.0}))[0]
    assert comm_warnings(scenario_with("paper", comm={"range": 3.5})) == []  # the starts lie 3.5 apart
    warned = comm_warnings(scenario_with("paper", comm={"range": 3.0}))
    assert len(warned) == 4 and "UAV 0's start" in warned[0]


def _modified(tmp_path: Path, new: str) -> Path:
    text, _ = scenario_text("paper")
    path = tmp_path / "bad.toml"
    path.write_text(text + "\n[comm]\n" + new + "\n")
    return path


@pytest.mark.parametrize(("table", "key"), [
    ("range = -1.0", "comm.range"),
    ("drop_prob = 1.5", "comm.drop_prob"),
    ("drop_prob = -0.1", "comm.drop_prob"),
    ("delay_steps = -1", "comm.delay_steps"),
    ("delay_steps = 1.5", "comm.delay_steps"),
    ("bandwidth = 3", "comm.bandwidth"),
])
def test_bad_comm_values_name_the_file_and_key(tmp_path: Path, table: str, key: str) -> None:
    path = _modified(tmp_path, table)
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    assert f"'{key}'" in str(err.value) and str(path) in str(err.value)


def test_the_shared_radio_rules_against_hand_made_cases() -> None:
    """The pure rules the env and the deployed agent share (:func:`sim.comm.message_reaches`)."""
    from sim.comm import message_reaches, survives_loss, within_range
    from sim.scenario import Comm

    receiver = np.array([0.0, 0.0, 0.0])
    senders = np.array([[3.0, 4.0, 0.0], [3.0, 4.0, 0.1], [0.0, 0.0, 5.0]])  # 5, just over 5, 5 (vertical)
    assert within_range(Comm(range=5.0), receiver, senders).tolist() == [True, False, True]
    assert within_range(Comm(), receiver, senders) is True  # no range: any distance
    lossy = Comm(drop_prob=0.25)
    assert survives_loss(lossy, np.array([0.0, 0.2499, 0.25, 0.9])).tolist() == [False, False, True, True]
    assert survives_loss(Comm(), None) is True  # no drops: no draw needed
    with pytest.raises(ValueError, match="drop_prob"):
        survives_loss(lossy, None)
    both = Comm(range=5.0, drop_prob=0.25)
    assert message_reaches(both, receiver, senders, np.array([0.9, 0.9, 0.1])).tolist() == [True, False, False]
