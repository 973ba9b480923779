"""``swarmsearch bench train --json``: what it reports is what the runs did, under a budget in
UAV-steps (one iteration each), so the outcome does not depend on the machine's speed; the time
split (env, acting, update) adds up to the run's wall clock."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from policy.rollout import evaluate_policy_file
from policy.train.loop import RunSetup
from policy.train.metrics_log import read_csv
from policy.train.ppo import PPOConfig
from sim.scenario import load_scenario
from sitl_bridge.cli import main

PAPER = load_scenario("paper")
PPO_ITERATION_UAV_STEPS = 64 * 64 * PAPER.n_uav  # PPOConfig's n_envs x n_steps x the scenario's UAVs
PAPER_N_ENVS = 16  # PaperConfig's n_envs: one episode per world per iteration
SPLIT_KEYS = ("env_s", "act_s", "update_s")


def test_bench_train_reports_each_algorithm_with_its_run(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["bench", "train", "--scenario", "paper", "--algo", "ppo", "--algo", "paper", "--uav-steps", "1",
               "--eval-episodes", "8", "--anchor-seconds", "0.2", "--out", str(tmp_path), "--json"])
    assert rc == 0
    report = json.loads(capsys.readouterr().out)
    assert report["scenario"] == "paper" and sorted(report["algos"]) == ["paper", "ppo"]
    assert report["uav_steps"] == 1 and report["machine"]["cpus"] >= 1
    for algo, fig in report["algos"].items():
        run_dir = tmp_path / algo
        assert fig["run_dir"] == str(run_dir)
        # one iteration: 1000 training episodes (the 99 % milestone, the variance rule) are out of reach
        assert fig["stopped_because"] == "uav-step budget"
        assert fig["reached_0.99_in_training"] is None
        rows = read_csv(run_dir / "metrics.csv")
        assert [int(r["iteration"]) for r in rows] == [1]
        assert fig["episodes"] == int(rows[0]["episodes"]) and fig["uav_steps"] == int(rows[0]["uav_steps"])
        assert fig["wall_s"] > 0 and fig["uav_steps_per_s"] > 0
        # the time split: env, acting and update each measured, their sum most of the training's wall clock
        split = [fig[k] for k in SPLIT_KEYS]
        assert min(split) > 0 and fig["other_s"] >= 0
        assert sum(split) + fig["other_s"] == pytest.approx(fig["wall_s"], abs=0.02)
        assert sum(split) >= 0.5 * fig["wall_s"]
        assert len(fig["load_1min"]) == 2
        # the greedy evaluation reported is the artifact's own, on the train command's seeded episodes
        again = evaluate_policy_file(run_dir / "policy.npz", PAPER, 8, RunSetup.eval_seed)
        assert fig["greedy_evaluation"] == {k: again[k] for k in fig["greedy_evaluation"]}
        assert fig["greedy_evaluation"]["episodes"] == 8
    assert report["algos"]["ppo"]["uav_steps"] == PPO_ITERATION_UAV_STEPS
    # the anchor: the env alone with PPO's worlds, stepped under the same load
    anchor = report["anchor"]
    assert anchor["n_envs"] == PPOConfig().n_envs and anchor["uav_steps_per_s"] > 0
    paper = report["algos"]["paper"]
    assert paper["episodes"] == PAPER_N_ENVS
    assert paper["uav_steps"] % (PAPER_N_ENVS * PAPER.n_uav) == 0
    assert paper["uav_steps"] <= PAPER.episode.max_steps * PAPER_N_ENVS * PAPER.n_uav


def test_against_a_revision_that_is_not_one_is_refused_before_any_training(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["bench", "train", "--scenario", "paper", "--algo", "ppo", "--uav-steps", "1", "--eval-episodes", "0",
               "--against", "no-such-revision-xyz", "--out", str(tmp_path), "--json"])
    assert rc == 2
    assert "--against no-such-revision-xyz: not a revision" in capsys.readouterr().err
    assert not (tmp_path / "ppo").exists()


@pytest.mark.slow
def test_against_head_trains_that_revision_back_to_back_as_the_anchor(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["bench", "train", "--scenario", "paper", "--algo", "ppo", "--uav-steps", "1", "--eval-episodes", "0",
               "--against", "HEAD", "--out", str(tmp_path), "--json"])
    assert rc == 0
    report = json.loads(capsys.readouterr().out)
    anchor, ppo = report["anchor"], report["algos"]["ppo"]
    assert anchor["revision"] == "HEAD" and anchor["stopped_because"] == "uav-step budget"
    # the same trainer, seed and budget: one iteration of the same size, the same episodes
    assert anchor["uav_steps"] == ppo["uav_steps"] == PPO_ITERATION_UAV_STEPS
    assert anchor["episodes"] == ppo["episodes"]
    assert anchor["uav_steps_per_s"] > 0 and read_csv(Path(anchor["run_dir"]) / "metrics.csv")
