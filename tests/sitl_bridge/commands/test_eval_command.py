"""``swarmsearch eval``: the table, the JSON object, several policies side by side, the CSV and errors."""

from __future__ import annotations

import json
import re

import pytest

from sitl_bridge.cli import main
from sitl_bridge.commands.evaluate import TABLE_COLUMNS, format_cell

ARGS = ["eval", "--scenario", "paper-random", "--episodes", "8", "--seed", "3", "--n-envs", "4"]
REQUIRED = ("success_rate", "success_ci95", "mean_steps_to_find_all", "p95_steps_to_find_all",
            "collisions_per_episode", "coverage")


def _json(capsys, *extra: str) -> dict:
    assert main([*ARGS, *extra, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_json_for_one_policy_has_the_keys_at_top_level(capsys) -> None:
    out = _json(capsys, "--policy", "lawnmower")
    for key in REQUIRED:
        assert key in out
    low, high = out["success_ci95"]
    assert 0.0 <= low <= out["success_rate"] <= high <= 1.0
    assert out["episodes"] == 8 and out["policy"] == "lawnmower" and out["scenario"] == "paper-random"
    assert "policies" not in out


def test_several_policies_side_by_side_and_the_table_agrees_with_json(capsys) -> None:
    policies = ["--policy", "lawnmower", "--policy", "random"]
    out = _json(capsys, *policies)
    assert list(out["policies"]) == ["lawnmower", "random"]
    assert {k: out[k] for k in REQUIRED} == {k: out["policies"]["lawnmower"][k] for k in REQUIRED}
    assert out["policies"]["lawnmower"]["success_rate"] > out["policies"]["random"]["success_rate"]
    assert main([*ARGS, *policies]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    cells_of = lambda line: re.split(r"\s{2,}", line.strip())  # noqa: E731
    assert cells_of(lines[1]) == ["policy"] + [h for h, _, _ in TABLE_COLUMNS]
    rows = {cells_of(line)[0]: cells_of(line)[1:] for line in lines[3:]}
    assert set(rows) == {"lawnmower", "random"}
    for name, cells in rows.items():
        summary = {**out["policies"][name], "mode": out["modes"][name]}
        expected = [format_cell(summary, key, fmt) for _, key, fmt in TABLE_COLUMNS]
        assert cells == expected


def test_same_seed_gives_identical_json(capsys) -> None:
    assert _json(capsys, "--policy", "random") == _json(capsys, "--policy", "random")


def test_csv_is_written(tmp_path, capsys) -> None:
    path = tmp_path / "episodes.csv"
    assert main([*ARGS, "--policy", "greedy-frontier", "--csv", str(path)]) == 0
    capsys.readouterr()
    lines = path.read_text().strip().splitlines()
    assert len(lines) == 1 + 8 and lines[1].startswith("paper-random,greedy-frontier,3,0,")


@pytest.mark.parametrize(("extra", "message"), [
    (["--policy", "no-such-policy"], "unknown policy 'no-such-policy'"),
    (["--policy", "missing.npz"], "missing.npz"),
    (["--policy", "random", "--policy", "random"], "given twice"),
    (["--policy", "random", "--episodes", "0"], "--episodes"),
])
def test_bad_input_exits_2_with_one_clear_line(capsys, extra: list[str], message: str) -> None:
    assert main([*ARGS, *extra]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert err.startswith("swarmsearch eval: error:")


def test_unknown_scenario_is_an_error(capsys) -> None:
    assert main(["eval", "--scenario", "nowhere", "--policy", "random", "--episodes", "1"]) == 2
    assert "nowhere" in capsys.readouterr().err


def _tiny_policy(path, scenario_name: str = "paper", recommended_mode: str = "greedy"):
    """A small random-weight discrete policy file for the paper scenario (paper5, 4 UAVs)."""
    import numpy as np

    from policy.runtime.artifact import save_artifact
    from policy.runtime.spec import NetworkSpec
    from sim.actions import action_set_for
    from sim.observation import OBS_LAYOUT_VERSION, observation_layout
    from sim.scenario import load_scenario

    scenario = load_scenario(scenario_name)
    dim = observation_layout(scenario).dim
    spec = NetworkSpec(obs_dim=dim, n_agents=scenario.n_uav, n_actions=5, hidden=(8,))
    rng = np.random.default_rng(0)
    weights = {k: rng.standard_normal(shape) * 0.1 for k, shape in spec.array_shapes().items()}
    return save_artifact(path, spec=spec, weights=weights, obs_mean=np.zeros(dim), obs_std=np.ones(dim),
                         obs_clip=5.0, layout_version=OBS_LAYOUT_VERSION, obs_names=None,
                         action_set=action_set_for("paper5"), scenario_name=scenario.name,
                         scenario_sha256=scenario.sha256, training={}, recommended_mode=recommended_mode)


def test_a_trained_policy_file_runs_beside_a_baseline(tmp_path, capsys) -> None:
    pytest.importorskip("policy.policy_controller", reason="trained-policy adapter not installed")
    path = str(_tiny_policy(tmp_path / "tiny.npz"))
    args = ["eval", "--scenario", "paper", "--episodes", "4", "--seed", "0", "--n-envs", "4", "--json"]
    sampled = []
    for mode in ("greedy", "sampled", "sampled"):
        assert main([*args, "--policy", path, "--policy", "lawnmower", "--mode", mode]) == 0
        out = json.loads(capsys.readouterr().out)
        assert list(out["policies"]) == [path, "lawnmower"] and out["mode"] == mode
        assert out["policies"]["lawnmower"]["success_rate"] == 1.0
        sampled.append(out["policies"][path])
    assert sampled[1] == sampled[2]  # sampled mode is seeded too
    # the scenario check: paper-random flies axis6+hover, the file acts with paper5
    assert main(["eval", "--scenario", "paper-random", "--policy", path, "--episodes", "1"]) == 2
    assert "action set 'paper5'" in capsys.readouterr().err


def test_by_default_a_policy_flies_the_mode_its_artifact_recommends(tmp_path, capsys) -> None:
    path = str(_tiny_policy(tmp_path / "sampled.npz", recommended_mode="sampled"))
    args = ["eval", "--scenario", "paper", "--episodes", "4", "--n-envs", "4", "--json", "--policy", path,
            "--policy", "lawnmower"]
    assert main(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["mode"] == "sampled" and out["modes"] == {path: "sampled", "lawnmower": "greedy"}
    assert main([*args, "--mode", "sampled"]) == 0
    assert json.loads(capsys.readouterr().out)["policies"] == out["policies"]
    assert main([*args, "--mode", "greedy"]) == 0
    assert json.loads(capsys.readouterr().out)["modes"][path] == "greedy"
