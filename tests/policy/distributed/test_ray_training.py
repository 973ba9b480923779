"""PPO with its rollouts collected by Ray actors (policy.train.ray_rollout) on a real local Ray
instance of 2 CPUs: it learns the tiny task as the single-process trainer does
(tests/policy/train/test_training.py), repeats exactly, survives a killed worker with the very
same results, resumes exactly, and trains the recurrent policy through the same rollout.

Slow: every run starts its workers (torch and the compiled env in each) on a loaded 2-core machine.
"""

from __future__ import annotations

import itertools
import os
import signal

import numpy as np
import pytest
import torch

from policy.runtime.artifact import load_artifact
from policy.train.loop import Budget, RunSetup, run_training
from policy.train.metrics_log import column, read_csv
from policy.train.ppo import PPOConfig, PPOTrainer
from policy.train.ray_rollout import RayPPOTrainer, split_envs, worker_seed

pytestmark = pytest.mark.slow

#: the test_training.py configuration: 32 worlds (16 per worker), 32 steps, lr 1e-3
CONFIG = PPOConfig(n_envs=32, n_steps=32, lr=1e-3)
ITERATIONS = 15
COMPARED = ("episodes", "uav_steps", "mean_return", "success_rate", "targets_found", "loss", "value_loss",
            "entropy")


def _clock():
    ticks = itertools.count()
    return lambda: float(next(ticks))


def _ray_run(run_dir, scenario, iterations, *, config=CONFIG, eval_episodes=0, resume=False, on_progress=None):
    """A Ray run of ``iterations`` on 2 workers; returns (summary, trainer figures, worker pids at the end)."""
    trainer = RayPPOTrainer(scenario, config, seed=0, device="cpu", workers=2)
    try:
        setup = RunSetup(run_dir=run_dir, scenario=scenario, command="test ray", seed=0, eval_episodes=eval_episodes,
                         eval_seed=5, checkpoint_every_s=0.0, ray_figures=trainer.figures)
        hook = (lambda row: on_progress(row, trainer)) if on_progress is not None else None
        summary = run_training(trainer, setup, Budget(max_iterations=iterations), clock=_clock(), resume=resume,
                               on_progress=hook)
        return summary, trainer.figures(), trainer.worker_pids()
    finally:
        trainer.close()


@pytest.fixture(scope="module")
def reference_run(ray_local, tiny_scenario, tmp_path_factory):
    """The uninterrupted Ray run every other test compares with."""
    run_dir = tmp_path_factory.mktemp("ray") / "reference"
    summary, figures, _ = _ray_run(run_dir, tiny_scenario, ITERATIONS, eval_episodes=200)
    return run_dir, summary, figures


def _rows_equal(dir_a, dir_b, iterations):
    rows_a, rows_b = read_csv(dir_a / "metrics.csv")[:iterations], read_csv(dir_b / "metrics.csv")
    assert [r["iteration"] for r in rows_b] == [str(i) for i in range(1, iterations + 1)]
    for name in COMPARED:
        np.testing.assert_array_equal(column(rows_a, name), column(rows_b, name), err_msg=name)


def test_split_and_seeds_of_the_workers():
    assert split_envs(32, 2) == [16, 16] and split_envs(7, 3) == [3, 2, 2]
    with pytest.raises(ValueError, match="--n-envs 1 is fewer than --ray-workers 2"):
        split_envs(1, 2)
    seeds = {worker_seed(0, w) for w in range(8)} | {worker_seed(1, w) for w in range(8)}
    assert len(seeds) == 16 and worker_seed(0, 1) == worker_seed(0, 1)


def test_ray_training_improves_success(tmp_path, tiny_scenario, reference_run):
    # the untrained policy: the learner's networks are built from the seed exactly as the local trainer's
    untrained = run_training(PPOTrainer(tiny_scenario, CONFIG, seed=0),
                             RunSetup(run_dir=tmp_path / "untrained", scenario=tiny_scenario, command="test",
                                      seed=0, eval_episodes=200, eval_seed=5),
                             Budget(max_iterations=0), clock=_clock())
    _, summary, figures = reference_run
    assert untrained["evaluation"]["success_rate"] <= 0.1
    assert summary["evaluation"]["success_rate"] >= 0.9
    assert summary["evaluation"]["collisions_per_episode"] == 0.0
    assert summary["training"]["uav_steps"] == ITERATIONS * 32 * 32 * 2
    assert summary["training"]["ray"]["workers"] == 2 and summary["training"]["ray"]["envs_per_worker"] == [16, 16]
    assert figures["timing"]["iterations"] == ITERATIONS and figures["timing"]["recollections"] == 0
    art = load_artifact(summary["policy"], scenario=tiny_scenario, strict_scenario=True)
    assert art.evaluation["success_rate"] == summary["evaluation"]["success_rate"]


def test_the_same_seed_and_worker_count_repeat_the_run(tmp_path, tiny_scenario, reference_run):
    _ray_run(tmp_path / "again", tiny_scenario, 4)
    _rows_equal(reference_run[0], tmp_path / "again", 4)


def test_a_killed_worker_is_replaced_and_the_run_is_unchanged(tmp_path, tiny_scenario, reference_run):
    killed: dict[int, int] = {}

    def kill(row, trainer):
        if row["iteration"] == 2:  # worker 0's process, by its PID
            killed[0] = trainer.worker_pids()[0]
            os.kill(killed[0], signal.SIGKILL)
        if row["iteration"] == 3:  # worker 1 through Ray; Ray restarts it
            import ray

            killed[1] = trainer.worker_pids()[1]
            ray.kill(trainer.workers[1], no_restart=False)

    _, figures, pids = _ray_run(tmp_path / "killed", tiny_scenario, 5, on_progress=kill)
    assert set(killed) == {0, 1}
    assert pids[0] != killed[0] and pids[1] != killed[1]  # new processes
    assert figures["timing"]["recollections"] >= 2
    _rows_equal(reference_run[0], tmp_path / "killed", 5)


def test_resume_continues_exactly(tmp_path, tiny_scenario, reference_run):
    def interrupt_at_3(row, trainer):
        del trainer
        if row["iteration"] == 3:
            raise KeyboardInterrupt  # after logging iteration 3, before its checkpoint

    with pytest.raises(KeyboardInterrupt):
        _ray_run(tmp_path / "b", tiny_scenario, 5, on_progress=interrupt_at_3)
    _ray_run(tmp_path / "b", tiny_scenario, 5, resume=True)
    _rows_equal(reference_run[0], tmp_path / "b", 5)


def test_resume_with_another_worker_count_is_refused(tmp_path, tiny_scenario, ray_local):
    _ray_run(tmp_path / "c", tiny_scenario, 1)
    trainer = RayPPOTrainer(tiny_scenario, CONFIG, seed=0, device="cpu", workers=1)
    try:
        setup = RunSetup(run_dir=tmp_path / "c", scenario=tiny_scenario, command="test", seed=0, eval_episodes=0)
        with pytest.raises(ValueError, match="cannot resume, 'ray_workers' was 2 and is now 1"):
            run_training(trainer, setup, Budget(max_iterations=2), clock=_clock(), resume=True)
    finally:
        trainer.close()


def test_the_recurrent_policy_trains_through_the_same_rollout(tmp_path, tiny_scenario, ray_local):
    config = PPOConfig(n_envs=8, n_steps=8, hidden=(16,), memory="gru")
    summary, figures, _ = _ray_run(tmp_path / "gru", tiny_scenario, 2, config=config, eval_episodes=8)
    assert figures["timing"]["iterations"] == 2
    rows = read_csv(tmp_path / "gru" / "metrics.csv")
    assert np.isfinite(column(rows, "loss")).all()
    art = load_artifact(summary["policy"], scenario=tiny_scenario, strict_scenario=True)
    assert art.spec.memory == "gru" and art.spec.state_dim > 0


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device: the GPU learner needs one")
def test_the_learner_on_cuda_with_workers_on_the_cpu(tmp_path, tiny_scenario, ray_local):
    trainer = RayPPOTrainer(tiny_scenario, CONFIG, seed=0, device="cuda", workers=2)
    try:
        assert next(trainer.learner.policy.parameters()).is_cuda
        setup = RunSetup(run_dir=tmp_path / "cuda", scenario=tiny_scenario, command="test", seed=0,
                         eval_episodes=200, eval_seed=5, device="cuda")
        summary = run_training(trainer, setup, Budget(max_iterations=ITERATIONS), clock=_clock())
    finally:
        trainer.close()
    assert summary["evaluation"]["success_rate"] >= 0.9


def test_bench_ray_train_reports_both_runs_and_rays_overhead(tmp_path, capsys, tiny_scenario_path, ray_local):
    import json

    from sitl_bridge.cli import main

    assert main(["bench", "ray-train", "--scenario", str(tiny_scenario_path), "--uav-steps", "2048", "--n-envs", "8",
                 "--eval-episodes", "0", "--out", str(tmp_path), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert set(report["runs"]) == {"local", "ray"} and report["cluster_cpus"] == 2
    for run in report["runs"].values():
        assert run["uav_steps"] >= 2048 and run["uav_steps_per_s"] > 0
    timing = report["runs"]["ray"]["ray"]["timing"]
    assert timing["iterations"] == report["runs"]["ray"]["iterations"]
    assert timing["ray_overhead_s"] >= 0  # a worker's rollout lies within the learner's wait for it
    assert report["ray_speed_vs_local"] > 0 and (tmp_path / "learning_curve.png").stat().st_size > 0
    assert json.loads((tmp_path / "bench.json").read_text()) == report
