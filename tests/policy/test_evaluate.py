"""policy.evaluate: exact episode counts, paired seeded episodes, the summary statistics and the CSV."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from policy.baselines import get_baseline
from policy.evaluate import EPISODE_COLUMNS, evaluate, summarize, wilson_interval, write_episodes_csv
from sim.scenario import load_scenario


@pytest.mark.parametrize(("k", "n", "low", "high"), [
    (95, 100, 0.8883, 0.9785),  # textbook Wilson 95% intervals (z = 1.96)
    (5, 10, 0.2366, 0.7634),
    (0, 10, 0.0, 0.2775),
    (10, 10, 0.7225, 1.0),
    (1, 1000, 0.00018, 0.00565),
])
def test_wilson_interval_matches_hand_computed_values(k: int, n: int, low: float, high: float) -> None:
    got = wilson_interval(k, n)
    assert got[0] == pytest.approx(low, abs=6e-5) and got[1] == pytest.approx(high, abs=6e-5)
    # and it solves |p - p_hat| = z sqrt(p (1 - p) / n) at both ends (the Wilson definition)
    z, p_hat = 1.959963984540054, k / n
    for p in got:
        if 0.0 < p < 1.0:
            assert abs(p - p_hat) == pytest.approx(z * math.sqrt(p * (1 - p) / n), rel=1e-9)


def test_summary_steps_are_over_successful_episodes() -> None:
    per_episode = {
        "success": np.array([True, True, True, False, True]),
        "steps_to_find_all": np.array([10.0, 20.0, 30.0, np.nan, 40.0]),
        "collisions": np.array([0, 1, 0, 2, 0]), "border_crossings": np.array([0, 0, 0, 5, 0]),
        "reflexes": np.zeros(5), "coverage": np.array([0.1, 0.2, 0.3, 0.4, 0.5]),
        "path_length": np.full(5, 10.0), "return": np.zeros(5), "targets_found": np.array([3, 3, 3, 1, 3]),
        "steps": np.array([10, 20, 30, 250, 40]),
    }
    s = summarize(per_episode)
    assert s["episodes"] == 5 and s["success_rate"] == 0.8
    assert s["success_ci95"] == pytest.approx(list(wilson_interval(4, 5)))
    assert s["mean_steps_to_find_all"] == 25.0
    assert s["p95_steps_to_find_all"] == pytest.approx(38.5)  # 30 + 0.85 * (40 - 30), linear
    assert s["collisions_per_episode"] == 0.6 and s["border_crossings_per_episode"] == 1.0
    assert s["coverage"] == pytest.approx(0.3)
    none = summarize({**per_episode, "success": np.zeros(5, bool)})
    assert none["mean_steps_to_find_all"] is None and none["p95_steps_to_find_all"] is None


def _run(name: str, episodes: int, seed: int, n_envs: int, scenario_name: str = "paper-random"):
    scenario = load_scenario(scenario_name)
    return evaluate(scenario, lambda: get_baseline(name, scenario, seed), episodes, seed, n_envs=n_envs,
                    policy_name=name)


def test_exactly_the_requested_episodes_are_counted() -> None:
    result = _run("lawnmower", 10, seed=0, n_envs=4)
    assert result.summary["episodes"] == 10
    assert result.per_episode["episode"].tolist() == list(range(10))
    assert result.per_episode["batch"].tolist() == [0] * 4 + [1] * 4 + [2] * 2
    assert set(result.per_episode) == set(EPISODE_COLUMNS)


def test_same_seed_same_results_and_a_shorter_run_is_a_prefix() -> None:
    a = _run("random", 10, seed=7, n_envs=4)
    b = _run("random", 10, seed=7, n_envs=4)
    c = _run("random", 10, seed=8, n_envs=4)
    short = _run("random", 6, seed=7, n_envs=4)
    for key in EPISODE_COLUMNS:
        assert np.array_equal(a.per_episode[key], b.per_episode[key], equal_nan=True), key
        assert np.array_equal(a.per_episode[key][:6], short.per_episode[key], equal_nan=True), key
    assert a.summary == b.summary
    assert not np.array_equal(a.per_episode["path_length"], c.per_episode["path_length"])


class _Recorder:
    """Wraps a controller and records the worlds it meets: layouts at reset, obstacles over time."""

    def __init__(self, inner) -> None:
        self.inner, self.layouts, self.obstacle_tracks = inner, [], []

    def reset(self, env) -> None:
        self.inner.reset(env)
        self.layouts.append((env.state.target_pos.copy(), env.state.obstacle_pos.copy()))

    def act(self, env, obs):
        if env.state.step.max() < 30:
            self.obstacle_tracks.append(env.state.obstacle_pos.copy())
        return self.inner.act(env, obs)


def test_every_controller_meets_the_same_episodes() -> None:
    scenario = load_scenario("paper-random")
    recorders = [_Recorder(get_baseline(name, scenario, 0)) for name in ("random", "lawnmower")]
    for rec in recorders:
        evaluate(scenario, lambda rec=rec: rec, 6, seed=3, n_envs=4)
    (a, b) = recorders
    assert len(a.layouts) == len(b.layouts) == 2
    for (ta, oa), (tb, ob) in zip(a.layouts, b.layouts, strict=True):
        assert np.array_equal(ta, tb) and np.array_equal(oa, ob)
    assert not np.array_equal(a.layouts[0][0], a.layouts[1][0])  # batches differ from each other
    n = min(len(a.obstacle_tracks), len(b.obstacle_tracks))
    assert n >= 30  # the random walk of the moving obstacle is the same under different actions
    assert all(np.array_equal(x, y) for x, y in zip(a.obstacle_tracks[:n], b.obstacle_tracks[:n], strict=True))


def test_bad_arguments_are_rejected() -> None:
    scenario = load_scenario("paper")
    with pytest.raises(ValueError, match="episodes"):
        evaluate(scenario, lambda: get_baseline("random", scenario), 0, seed=0)
    with pytest.raises(ValueError, match="n_envs"):
        evaluate(scenario, lambda: get_baseline("random", scenario), 3, seed=0, n_envs=0)


def test_csv_has_one_row_per_episode_per_policy(tmp_path) -> None:
    results = [_run(name, 5, seed=1, n_envs=5, scenario_name="paper") for name in ("random", "lawnmower")]
    path = write_episodes_csv(tmp_path / "out" / "episodes.csv", results)
    with path.open() as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 10 and [r["policy"] for r in rows] == ["random"] * 5 + ["lawnmower"] * 5
    lawn = rows[5:]
    assert [int(r["success"]) for r in lawn] == results[1].per_episode["success"].astype(int).tolist()
    assert [float(r["path_length"]) for r in lawn] == pytest.approx(results[1].per_episode["path_length"].tolist())
    failed = [r for r in rows[:5] if r["success"] == "0"]
    assert failed and all(r["steps_to_find_all"] == "" for r in failed)  # NaN -> empty cell


def test_baselines_and_evaluation_do_not_import_torch() -> None:
    import subprocess
    import sys

    code = ("import sys\n"
            "from sitl_bridge.cli import main\n"
            "assert main(['eval', '--scenario', 'paper', '--episodes', '2', '--n-envs', '2', '--json']) == 0\n"
            "import policy.controllers, policy.evaluate, policy.baselines\n"
            "assert 'torch' not in sys.modules, 'torch was imported'\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 0, done.stderr
    assert '"success_rate"' in done.stdout
