"""The typed training seam: :class:`TrainConfig` (defaults, validation naming the option), the
command line's mapping onto it, and :func:`train` with its resume."""

from __future__ import annotations

import argparse
import itertools
from pathlib import Path

import numpy as np
import pytest

from policy.runtime.artifact import load_artifact
from policy.train.api import TRAINERS, TrainResult, train, trainer_config
from policy.train.budget import Budget
from policy.train.checkpoint import CheckpointError
from policy.train.config import ALGOS, TrainConfig
from policy.train.paper_algorithm import PaperConfig
from policy.train.ppo import PPOConfig
from sitl_bridge.commands import train as train_command


def _clock():  # one second per call: budgets below are in UAV-steps, never in seconds
    ticks = itertools.count()
    return lambda: float(next(ticks))


def _parse(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    train_command.add_arguments(parser)
    return parser.parse_args(["--scenario", "paper", "--out", "runs/x", *argv])


def test_every_algorithm_the_config_accepts_has_a_trainer() -> None:
    assert tuple(TRAINERS) == ALGOS
    assert all(trainer.algo == algo for algo, (trainer, _) in TRAINERS.items())


def test_options_not_given_take_the_defaults_of_train_config() -> None:
    assert train_command.train_config(_parse()) == TrainConfig(scenario="paper", out=Path("runs/x"))
    assert TrainConfig("paper", Path("o")).budget() == Budget(max_uav_steps=20_000_000)
    assert TrainConfig("paper", Path("o"), algo="paper").budget() == Budget(max_episodes=1_000_000)
    assert trainer_config(TrainConfig("paper", Path("o"))) == PPOConfig()
    assert trainer_config(TrainConfig("paper", Path("o"), algo="paper")) == PaperConfig()


def test_every_option_maps_onto_its_field() -> None:
    args = _parse("--seed", "3", "--resume", "--device", "cpu", "--threads", "2", "--uav-steps", "500",
                  "--max-seconds", "60", "--stop-at-success", "0.9", "--no-stopping-rule", "--n-envs", "8",
                  "--lr", "0.001", "--hidden", "32,16", "--gamma", "0.9", "--n-steps", "16", "--epochs", "2",
                  "--minibatches", "2", "--ent-coef", "0.02", "--ent-coef-final", "0.001", "--anneal", "1000",
                  "--central-critic", "--team-reward", "0.5", "--ablate-avoidance", "--eval-episodes", "7",
                  "--checkpoint-every", "5")
    config = train_command.train_config(args, command="swarmsearch train ...")
    assert config == TrainConfig(
        scenario="paper", out=Path("runs/x"), seed=3, resume=True, device="cpu", threads=2, uav_steps=500,
        max_seconds=60.0, stop_at_success=0.9, use_stopping_rule=False, n_envs=8, lr=0.001, hidden=(32, 16),
        gamma=0.9, n_steps=16, epochs=2, minibatches=2, ent_coef=0.02, ent_coef_final=0.001,
        anneal_uav_steps=1000, central_critic=True, team_reward=0.5, ablate_avoidance=True, eval_episodes=7,
        checkpoint_every_s=5.0, command="swarmsearch train ...")
    assert trainer_config(config) == PPOConfig(
        n_envs=8, lr=0.001, hidden=(32, 16), gamma=0.9, n_steps=16, epochs=2, minibatches=2, ent_coef=0.02,
        ent_coef_final=0.001, anneal_uav_steps=1000, central_critic=True, team_reward=0.5, ablate_avoidance=True)
    assert config.budget() == Budget(max_uav_steps=500, max_seconds=60.0, stop_at_success=0.9,
                                     use_stopping_rule=False)
    paper = train_command.train_config(_parse("--algo", "paper", "--episodes", "40", "--epsilon-decay-episodes",
                                              "100", "--stop-threshold", "3", "--stop-window", "4"))
    assert trainer_config(paper) == PaperConfig(epsilon_decay_episodes=100.0, stop_threshold=3.0, stop_window=4)
    assert paper.budget() == Budget(max_episodes=40)


@pytest.mark.parametrize(("given", "message"), [
    ({"n_envs": 0}, "--n-envs must be >= 1, got 0"),
    ({"anneal_uav_steps": -5}, "--anneal must be >= 1"),
    ({"stop_at_success": 1.5}, r"--stop-at-success must be in \(0, 1\]"),
    ({"team_reward": 2.0}, r"--team-reward must be in \[0, 1\]"),
    ({"checkpoint_every_s": -1.0}, "--checkpoint-every must be >= 0"),
    ({"lr": float("nan")}, "--lr must be > 0"),
    ({"n_steps": 2.5}, "--n-steps takes a whole number"),
    ({"hidden": (64, 0)}, "--hidden sizes must be positive"),
    ({"algo": "sac"}, "--algo must be one of ppo, paper"),
    ({"algo": "paper", "central_critic": True}, "--central-critic is an option of --algo ppo, not --algo paper"),
    ({"stop_window": 3}, "--stop-window is an option of --algo paper, not --algo ppo"),
])
def test_a_bad_value_is_an_error_naming_the_option(given: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        TrainConfig(scenario="paper", out=Path("o"), **given)


def test_the_command_line_reports_a_bad_option_in_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from sitl_bridge.cli import main

    assert main(["train", "--scenario", "paper", "--out", str(tmp_path / "r"), "--n-envs", "0"]) == 2
    assert "swarmsearch train: error: --n-envs must be >= 1, got 0" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


def _config(tiny_scenario_path: Path, out: Path, uav_steps: int, **kw) -> TrainConfig:
    return TrainConfig(scenario=str(tiny_scenario_path), out=out, device="cpu", uav_steps=uav_steps, n_envs=4,
                       n_steps=8, hidden=(16,), eval_episodes=4, checkpoint_every_s=0.0, **kw)


def test_train_returns_the_run_and_resumes_to_the_same_policy(tmp_path: Path, tiny_scenario_path: Path) -> None:
    iteration = 4 * 8 * 2  # envs x steps x the tiny scenario's two UAVs
    rows: list[dict] = []
    straight = train(_config(tiny_scenario_path, tmp_path / "a", 3 * iteration), clock=_clock(), progress=rows.append)
    assert isinstance(straight, TrainResult) and straight.run_dir == tmp_path / "a"
    assert straight.stopped_because == "uav-step budget" and straight.training["uav_steps"] == 3 * iteration
    assert [row["iteration"] for row in rows] == [1, 2, 3]
    assert straight.artifact_path == tmp_path / "a" / "policy.npz" and straight.evaluation["episodes"] == 4
    assert straight.training["command"] == f"swarmsearch train {tiny_scenario_path} (API)"

    train(_config(tiny_scenario_path, tmp_path / "b", iteration), clock=_clock())
    resumed = train(_config(tiny_scenario_path, tmp_path / "b", 3 * iteration, resume=True), clock=_clock())
    assert resumed.training["iterations"] == 3 and resumed.evaluation == straight.evaluation
    a, b = load_artifact(straight.artifact_path), load_artifact(resumed.artifact_path)
    for name, weights in a.weights.items():
        np.testing.assert_array_equal(weights, b.weights[name])
    with pytest.raises(CheckpointError, match="'seed' was 0 and is now 1"):
        train(_config(tiny_scenario_path, tmp_path / "b", 4 * iteration, resume=True, seed=1), clock=_clock())
