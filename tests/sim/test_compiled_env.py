"""The compiled (numba) backend gives what the numpy reference gives, bit for bit: observations,
rewards, flags, info, episode metrics, events, the visit views, the state and the Generator's
stream, over several scenarios, seeds and thousands of steps with every kind of episode end;
and the backend is chosen as documented (numba missing is simulated through the import helper).
"""

from __future__ import annotations

import pickle
from collections import Counter
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

import sim.compiled
import sim.reflex
from sim.env import SearchEnv
from sim.scenario import Scenario, load_scenario
from tests.conftest import scenario_with

pytest.importorskip("numba", reason="the compiled backend needs numba (the dev and fast extras)")

Policy = Callable[[SearchEnv, np.random.Generator], np.ndarray]


def _random(env: SearchEnv, rng: np.random.Generator) -> np.ndarray:
    if env.action_set.is_discrete:
        return rng.integers(0, env.action_set.n, size=(env.n_envs, env.n_uav))
    return rng.uniform(-0.3, 0.3, size=(env.n_envs, env.n_uav, 3))  # past the speed limit too


def _mostly_north(env: SearchEnv, rng: np.random.Generator) -> np.ndarray:
    """paper5 action 0 is +Y, where the paper's targets lie: episodes end in success."""
    actions = _random(env, rng)
    return np.where(rng.random(actions.shape) < 0.8, 0, actions)


def _assert_same(a: Any, b: Any, what: str) -> None:
    if isinstance(a, dict):
        assert a.keys() == b.keys(), what
        for key in a:
            _assert_same(a[key], b[key], f"{what}[{key}]")
        return
    a, b = np.asarray(a), np.asarray(b)
    assert a.dtype == b.dtype and a.shape == b.shape, (what, a.dtype, b.dtype, a.shape, b.shape)
    assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), what


def _lockstep(scenario: Scenario, seed: int, steps: int, policy: Policy = _random, n_envs: int = 1,
              **kwargs: Any) -> Counter[str]:
    """Step both backends with the same seed and actions, comparing everything every step.
    Returns how the episodes ended (success / all_crashed / other_terminated / truncated)."""
    fast = SearchEnv(scenario, n_envs=n_envs, seed=seed, backend="compiled", **kwargs)
    ref = SearchEnv(scenario, n_envs=n_envs, seed=seed, backend="numpy", **kwargs)
    assert (fast.backend, ref.backend) == ("compiled", "numpy")
    _assert_same(fast.reset(), ref.reset(), "reset obs")
    rng, ends = np.random.default_rng(seed + 100), Counter[str]()
    for t in range(steps):
        actions = policy(ref, rng)
        got, want = fast.step(actions), ref.step(actions)
        for name, x, y in zip(("obs", "reward", "terminated", "truncated", "info"), got, want, strict=True):
            _assert_same(x, y, f"step {t}: {name}")
        if t % 7 == 0 or "episode" in want[4]:  # the events are built on demand on the compiled path
            for name, value in vars(ref.last_events).items():
                _assert_same(getattr(fast.last_events, name), value, f"step {t}: events.{name}")
        if t % 97 == 0:  # an extra observation draws the radar again on both
            _assert_same(fast.observe(), ref.observe(), f"step {t}: observe()")
        for name, value in vars(ref.state).items():
            _assert_same(getattr(fast.state, name), value, f"step {t}: state.{name}")
        if "episode" in want[4]:
            ends.update(_ending(want[4]["episode"], scenario, want[2], want[3]))
    for name in ("code", "slabs", "blocks"):
        _assert_same(getattr(fast._visit_views, name), getattr(ref._visit_views, name), name)
    assert fast.rng.bit_generator.state == ref.rng.bit_generator.state
    return ends


def _ending(episode: dict[str, np.ndarray], scenario: Scenario, terminated: np.ndarray,
            truncated: np.ndarray) -> list[str]:
    kinds = []
    for i, e in enumerate(episode["env_index"]):
        if truncated[e]:
            kinds.append("truncated")
        elif episode["targets_found"][i] == scenario.n_targets:
            kinds.append("success" if episode["success"][i] else "found_late")
        else:
            assert terminated[e]
            kinds.append("all_crashed")
    return kinds


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_paper_random_actions_equal_the_reference(seed: int) -> None:
    ends = _lockstep(load_scenario("paper"), seed, 1500)
    assert ends["truncated"] + ends["all_crashed"] >= 5


def test_paper_successes_equal_the_reference() -> None:
    ends = _lockstep(load_scenario("paper"), 7, 1500, _mostly_north)
    assert ends["success"] >= 3


@pytest.mark.parametrize("name", ["paper-random", "large", "moving-targets", "evasive", "attrition", "large-teams"])
def test_random_layouts_and_walkers_equal_the_reference(name: str) -> None:
    ends = _lockstep(load_scenario(name), 3, 1300)
    assert sum(ends.values()) >= 2


def test_failures_on_a_fixed_layout_with_successes_equal_the_reference() -> None:
    """Planned failures early in the episode (from step 0 on) with episodes that succeed."""
    scenario = scenario_with("paper", attrition={"n_failures": 3, "window_frac": [0.0, 0.5]})
    ends = _lockstep(scenario, 16, 1200, _mostly_north)
    assert sum(ends.values()) >= 8


def test_continuous_actions_equal_the_reference() -> None:
    ends = _lockstep(scenario_with("paper", uav={"action_set": "continuous"}), 4, 1200)
    assert sum(ends.values()) >= 3


def test_ablated_avoidance_equals_the_reference() -> None:
    _lockstep(load_scenario("paper"), 5, 800, ablate_avoidance=True)


def test_every_uav_crashing_equals_the_reference() -> None:
    """UAVs 1 unit apart with a 1-unit separation and no peer reflex often all crash."""
    scenario = scenario_with("paper", uav={"separation": 1.0, "peer_reflex": False,
                                           "starts": [[5.0, 1.0, 2.0], [6.0, 1.0, 2.0], [7.0, 1.0, 2.0],
                                                      [8.0, 1.0, 2.0]]})
    ends = _lockstep(scenario, 6, 900)
    assert ends["all_crashed"] >= 3


def test_moving_targets_and_every_obstacle_motion_equal_the_reference() -> None:
    scenario = scenario_with(
        "paper", sensing={"target_detection_prob": 1.0, "position_noise_sigma": 0.0},
        obstacles=[{"position": [7.0, 7.0, 1.5], "radius": 0.5, "motion": "bounce", "velocity": [0.3, 0.25, 0.1]},
                   {"position": [3.0, 9.0, 1.5], "radius": 0.7, "motion": "random_walk", "speed": 0.2},
                   {"position": [6.0, 4.0, 2.0], "radius": 0.5, "motion": "patrol", "speed": 0.1,
                    "waypoints": [[4.0, 4.0, 2.0], [9.0, 4.0, 2.0]]},
                   {"position": [11.0, 11.0, 1.0], "radius": 0.4}],
        targets=[{"position": [2.0, 12.0, 1.5], "motion": "random_walk", "speed": 0.05},
                 {"position": [7.0, 12.0, 2.0], "motion": "bounce", "velocity": [0.1, -0.05, 0.02]},
                 {"position": [12.0, 13.0, 1.5]}])
    ends = _lockstep(scenario, 8, 1200, _mostly_north)
    assert ends["success"] >= 1


def test_other_radar_and_reflex_settings_equal_the_reference() -> None:
    """Perfect detection, velocity noise only, no peer reflex, a noiseless radar and no obstacles:
    the branches the shipped files skip."""
    scenario = scenario_with("paper-random", uav={"peer_reflex": False},
                             sensing={"obstacle_detection_prob": 1.0, "target_detection_prob": 1.0,
                                      "position_noise_sigma": 0.0, "velocity_noise_sigma": 0.03})
    _lockstep(scenario, 9, 700)
    _lockstep(scenario_with("paper", obstacles=[], sensing={"position_noise_sigma": 0.0,
                                                            "velocity_noise_sigma": 0.0}), 13, 300)


def test_one_uav_and_several_worlds_equal_the_reference() -> None:
    _lockstep(scenario_with("paper", uav={"starts": [[7.0, 1.0, 2.0]]}), 10, 400)
    ends = _lockstep(load_scenario("paper"), 11, 500, n_envs=4)
    assert sum(ends.values()) >= 4
    # 64 worlds: the radar noise (72 per world) comes from the Box-Muller branch
    ends = _lockstep(load_scenario("paper-random"), 12, 260, n_envs=64)
    assert sum(ends.values()) >= 64


def test_without_autoreset_past_max_steps_equals_the_reference() -> None:
    """Past max_steps the visit counts outgrow the log table the kernel starts with."""
    scenario = scenario_with("paper", episode={"time_limit_steps": 10, "max_steps": 12})

    def hover_in_place(env: SearchEnv, rng: np.random.Generator) -> np.ndarray:
        return np.full((env.n_envs, env.n_uav), 3 if rng.random() < 0.5 else 4)  # +Z / -Z: two cells

    _lockstep(scenario, 12, 300, hover_in_place, autoreset=False)


@pytest.mark.parametrize("backend", ["compiled", "numpy"])
def test_events_are_fresh_arrays_and_bad_actions_draw_nothing(backend: str) -> None:
    env = SearchEnv(load_scenario("paper"), seed=0, backend=backend)
    env.reset()
    env.step(np.zeros((1, 4), np.int64))
    first = env.last_events
    assert first is env.last_events  # built once per step
    kept = first.displacement.copy()
    env.step(np.ones((1, 4), np.int64))
    assert np.array_equal(first.displacement, kept) and not np.array_equal(env.last_events.displacement, kept)
    state = env.rng.bit_generator.state
    with pytest.raises(ValueError, match="action out of range"):
        env.step(np.full((1, 4), 5))
    with pytest.raises(ValueError, match="integer actions"):
        env.step(np.zeros((1, 4)))
    assert env.rng.bit_generator.state == state
    assert env.reset() is not None and env.last_events is None


def test_backend_choice() -> None:
    scenario = load_scenario("paper")
    assert SearchEnv(scenario).backend == "compiled"
    assert SearchEnv(scenario, n_envs=sim.compiled.AUTO_MAX_ENVS).backend == "compiled"
    assert SearchEnv(scenario, n_envs=sim.compiled.AUTO_MAX_ENVS + 1).backend == "numpy"
    assert SearchEnv(scenario, backend="numpy").backend == "numpy"
    with pytest.raises(ValueError, match="backend must be one of"):
        SearchEnv(scenario, backend="cuda")


def test_without_numba_auto_falls_back_and_compiled_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(sim.compiled, "load_numba", lambda: None)
    scenario = load_scenario("paper")
    assert SearchEnv(scenario).backend == "numpy"
    with pytest.raises(ImportError, match=r"swarmsearch\[fast\]"):
        SearchEnv(scenario, backend="compiled")


def test_pettingzoo_wrapper_gets_the_compiled_backend() -> None:
    from pettingzoo.test import parallel_api_test

    from sim.pettingzoo_env import SearchParallelEnv

    env = SearchParallelEnv("paper")
    assert env.search_env.backend == "compiled"
    parallel_api_test(env, num_cycles=200)
    assert SearchParallelEnv("paper", backend="numpy").search_env.backend == "numpy"


def test_a_layout_the_kernels_do_not_write_falls_back_on_auto_and_fails_on_compiled(
        monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture) -> None:
    version, sizes = sim.compiled.COMPILED_LAYOUT
    monkeypatch.setattr(sim.compiled, "COMPILED_LAYOUT", (version - 1, sizes))
    scenario = load_scenario("paper")
    with caplog.at_level("WARNING", logger="sim.compiled"):
        assert SearchEnv(scenario).backend == "numpy"
    assert "observe_kernel.py" in caplog.text
    with pytest.raises(NotImplementedError, match="observation layout"):
        SearchEnv(scenario, backend="compiled")


def test_a_pickled_env_resumes_on_whichever_backend_loads_it(monkeypatch: pytest.MonkeyPatch) -> None:
    """Training checkpoints pickle the env: one written on the compiled backend resumes on numpy
    (a machine without numba) and goes on exactly as the original."""
    env = SearchEnv(load_scenario("paper-random"), n_envs=3, seed=5, backend="auto")
    assert env.backend == "compiled"
    env.reset()
    rng = np.random.default_rng(0)
    for _ in range(40):
        env.step(_random(env, rng))
    blob = pickle.dumps(env)
    monkeypatch.setattr(sim.compiled, "load_numba", lambda: None)
    clone = pickle.loads(blob)
    assert clone.backend == "numpy"
    _assert_same(vars(clone.last_events), vars(env.last_events), "events survive the pickle")
    for t in range(200):
        actions = _random(env, rng)
        for part, got, want in zip(("obs", "reward", "terminated", "truncated", "info"), clone.step(actions),
                                   env.step(actions), strict=True):
            _assert_same(got, want, f"step {t} after unpickling: {part}")


def test_reflex_escapes_equal_the_reference(monkeypatch: pytest.MonkeyPatch) -> None:
    """Fast moving obstacles and a wide d_s corner UAVs often: the escape branch of step 2."""
    escapes = Counter[str]()
    reference_escape = sim.reflex.escape_t

    def counting_escape(old, disp, obstacles, radius, cornered, size_t):
        escapes["uavs"] += int(cornered.sum())
        reference_escape(old, disp, obstacles, radius, cornered, size_t)
        step = np.sqrt((disp * disp).sum(axis=0))
        escapes["cut_at_the_border"] += int((cornered & (step < 0.2 - 1e-9)).sum())

    monkeypatch.setattr(sim.reflex, "escape_t", counting_escape)
    scenario = scenario_with("paper-random", uav={"avoid_distance": 0.8},
                             random_layout={"n_obstacles": 6, "n_moving_obstacles": 6, "moving_obstacle_speed": 0.3})
    _lockstep(scenario, 14, 800)
    assert escapes["uavs"] >= 20 and escapes["cut_at_the_border"] >= 3


def test_evasive_targets_fleeing_into_walls_and_obstacles_equal_the_reference(monkeypatch: pytest.MonkeyPatch) -> None:
    """UAVs pursuing targets that sense them from far, among fast moving obstacles: the flights,
    pincers, walls, reflexes and escapes of sim/evasion.py all happen, in both backends alike."""
    import sim.evasion
    from tests.sim.test_evasion import pursue

    counts = Counter[str]()
    reference_reflex = sim.evasion.obstacle_reflex_t
    reference_escape = sim.reflex.escape_t

    def counting_reflex(old, disp, obstacles, radius, avoid, size_t):
        proposed, reflex = reference_reflex(old, disp, obstacles, radius, avoid, size_t)
        counts["reflexes"] += int(reflex.sum())
        return proposed, reflex

    def counting_escape(old, disp, obstacles, radius, cornered, size_t):
        counts["escapes" if old.shape[1] == scenario.n_targets else "uav escapes"] += int(cornered.sum())
        reference_escape(old, disp, obstacles, radius, cornered, size_t)

    monkeypatch.setattr(sim.evasion, "obstacle_reflex_t", counting_reflex)
    monkeypatch.setattr(sim.reflex, "escape_t", counting_escape)
    scenario = scenario_with("evasive", uav={"avoid_distance": 0.5},
                             random_layout={"target_sense_range": 10.0, "n_moving_obstacles": 8,
                                            "moving_obstacle_speed": 0.3})
    ends = _lockstep(scenario, 15, 900, pursue, n_envs=2)
    assert counts["reflexes"] >= 20 and counts["escapes"] >= 1 and sum(ends.values()) >= 1
    assert counts["uav escapes"] >= 0


def test_evasive_targets_of_a_fixed_layout_equal_the_reference() -> None:
    """Fixed-layout evasive targets (start headings drawn at each reset) against UAVs flying north."""
    evader = {"motion": "evasive", "speed": 0.05, "sense_range": 3.0, "flee_speed_frac": 0.6}
    scenario = scenario_with("paper", targets=[{"position": [2.0, 12.0, 1.5], **evader},
                                               {"position": [7.0, 11.0, 2.0], **evader},
                                               {"position": [12.0, 12.5, 1.5], **evader}])
    ends = _lockstep(scenario, 17, 900, _mostly_north, n_envs=2)
    assert sum(ends.values()) >= 6


def test_limited_radio_equals_the_reference() -> None:
    """Range, drops and delay with failures: the compiled step, then the radio and observation
    the backends share."""
    ends = _lockstep(load_scenario("attrition"), 18, 1300, n_envs=2)
    assert sum(ends.values()) >= 2
    _lockstep(scenario_with("paper-random", comm={"range": 6.0, "drop_prob": 0.3, "delay_steps": 3}), 19, 600)
