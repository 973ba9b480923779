import itertools

import numpy as np
import pytest
import torch

from policy.atomic import atomic_write
from policy.train.checkpoint import CheckpointError
from policy.train.loop import Budget, RunSetup, run_training
from policy.train.metrics_log import column, read_csv
from policy.train.paper_algorithm import PaperConfig, PaperTrainer
from policy.train.ppo import PPOConfig, PPOTrainer


def _clock():
    ticks = itertools.count()
    return lambda: float(next(ticks))


def _trainer(algo, scenario, seed=0):
    if algo == "ppo":
        return PPOTrainer(scenario, PPOConfig(n_envs=4, n_steps=8, hidden=(16,)), seed=seed)
    return PaperTrainer(scenario, PaperConfig(n_envs=3, hidden=(16,), lr=1e-3), seed=seed)


def _run(algo, scenario, run_dir, iterations, resume=False, on_progress=None, seed=0):
    trainer = _trainer(algo, scenario, seed)
    setup = RunSetup(run_dir=run_dir, scenario=scenario, command="test", seed=seed, eval_episodes=0,
                     checkpoint_every_s=0.0)
    run_training(trainer, setup, Budget(max_iterations=iterations), clock=_clock(), resume=resume,
                 on_progress=on_progress)
    return trainer


def _params(trainer):
    return [p.detach().clone() for p in trainer.policy.parameters()]


@pytest.mark.parametrize("algo", ["ppo", "paper"])
def test_resume_after_a_kill_continues_exactly(tmp_path, tiny_scenario, algo):
    straight = _run(algo, tiny_scenario, tmp_path / "a", iterations=4)

    def kill_at_3(row):
        if row["iteration"] == 3:
            raise KeyboardInterrupt  # dies after logging iteration 3, before its checkpoint

    with pytest.raises(KeyboardInterrupt):
        _run(algo, tiny_scenario, tmp_path / "b", iterations=4, on_progress=kill_at_3)
    assert [int(r["iteration"]) for r in read_csv(tmp_path / "b" / "metrics.csv")] == [1, 2, 3]
    resumed = _run(algo, tiny_scenario, tmp_path / "b", iterations=4, resume=True)
    for a, b in zip(_params(straight), _params(resumed), strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    rows_a, rows_b = read_csv(tmp_path / "a" / "metrics.csv"), read_csv(tmp_path / "b" / "metrics.csv")
    assert [r["iteration"] for r in rows_b] == ["1", "2", "3", "4"]
    for name in ("episodes", "uav_steps", "mean_return", "loss"):
        np.testing.assert_array_equal(column(rows_a, name), column(rows_b, name))
    assert (tmp_path / "b" / "policy.npz").is_file()


def test_resume_refuses_another_seed_and_fresh_run_refuses_used_folder(tmp_path, tiny_scenario):
    _run("ppo", tiny_scenario, tmp_path / "a", iterations=1)
    with pytest.raises(CheckpointError, match="'seed' was 0 and is now 1"):
        _run("ppo", tiny_scenario, tmp_path / "a", iterations=2, resume=True, seed=1)
    with pytest.raises(CheckpointError, match="--algo ppo, not paper"):
        _run("paper", tiny_scenario, tmp_path / "a", iterations=2, resume=True)
    with pytest.raises(ValueError, match="already holds a training run"):
        _run("ppo", tiny_scenario, tmp_path / "a", iterations=1)
    with pytest.raises(CheckpointError, match="no checkpoint"):
        _run("ppo", tiny_scenario, tmp_path / "empty", iterations=1, resume=True)


def test_atomic_write_keeps_the_old_file_when_writing_fails(tmp_path):
    target = tmp_path / "checkpoint.pt"
    atomic_write(target, lambda h: h.write(b"old"))

    def broken(handle):
        handle.write(b"half")
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        atomic_write(target, broken)
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["checkpoint.pt"]


def test_atomic_write_makes_readable_files_and_keeps_modes(tmp_path):
    fresh = atomic_write(tmp_path / "a.npz", lambda h: h.write(b"x"))
    assert fresh.stat().st_mode & 0o777 == 0o644
    fresh.chmod(0o600)
    atomic_write(fresh, lambda h: h.write(b"y"))
    assert fresh.stat().st_mode & 0o777 == 0o600 and fresh.read_bytes() == b"y"
