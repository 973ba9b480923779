"""The learner on a GPU (``--device cuda``), the envs on the CPU: it learns the tiny task as on the
CPU (tests/policy/train/test_training.py). Skipped, and so not counted as passing, where torch
sees no CUDA device; the refusal there is in test_bad_input.py."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import torch

from policy.train.loop import Budget, RunSetup, run_training
from policy.train.ppo import PPOConfig, PPOTrainer

pytestmark = pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device: the GPU learner needs one")


def test_learner_on_cuda_learns_and_the_envs_stay_on_the_cpu(tmp_path, tiny_scenario):
    trainer = PPOTrainer(tiny_scenario, PPOConfig(n_envs=32, n_steps=32, lr=1e-3), seed=0, device="cuda")
    assert next(trainer.policy.parameters()).is_cuda and next(trainer.critic.parameters()).is_cuda
    assert isinstance(trainer.obs, np.ndarray)  # the env's observations: numpy, on the CPU
    ticks = itertools.count()
    setup = RunSetup(run_dir=tmp_path / "cuda", scenario=tiny_scenario, command="test cuda", seed=0,
                     device="cuda", eval_episodes=200, eval_seed=5)
    summary = run_training(trainer, setup, Budget(max_iterations=15), clock=lambda: float(next(ticks)))
    assert summary["evaluation"]["success_rate"] >= 0.9
    assert summary["training"]["device"] == "cuda"
