"""PPO that starts by imitating a scripted baseline (``--imitate``): the expert flies the first
rollouts, the actor learns its actions and the critic its returns, then PPO takes over."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from policy.baselines import get_baseline
from policy.train.config import TrainConfig
from policy.train.ppo import PPOConfig, PPOTrainer
from sim.env import SearchEnv


def _agreement(trainer: PPOTrainer, scenario, steps: int = 120) -> float:
    """Share of the decisions where the policy's most probable action is the lawnmower's, over a
    fresh seeded batch of worlds the lawnmower flies."""
    env = SearchEnv(scenario, n_envs=16, seed=123)
    expert = get_baseline("lawnmower", scenario)
    obs = env.reset()
    expert.reset(env)
    same, total = 0, 0
    memory = np.zeros((env.n_envs, env.n_uav, trainer.spec.state_dim), np.float32)
    for _ in range(steps):
        wanted = np.asarray(expert.act(env, obs))
        with torch.inference_mode():
            x = torch.as_tensor(trainer._normalized(obs, update=False))
            if trainer.recurrent:
                out, state = trainer.policy.step(x, torch.as_tensor(memory))
                memory = state.numpy()
            else:
                out = trainer.policy(x)
        chosen = out.argmax(dim=-1).numpy()
        active = env.state.uav_active
        same += int((chosen == wanted)[active].sum())
        total += int(active.sum())
        obs, _, terminated, truncated, _ = env.step(wanted)
        memory[terminated | truncated] = 0.0
    return same / total


@pytest.mark.parametrize("memory", ["none", "gru"])
def test_imitation_learns_the_expert_then_ppo_takes_over(tiny_scenario, memory, caplog) -> None:
    steps_per_iteration = 16 * 32 * tiny_scenario.n_uav
    config = PPOConfig(n_envs=16, n_steps=32, lr=3e-3, hidden=(32,), memory=memory, imitate="lawnmower",
                       imitate_uav_steps=12 * steps_per_iteration)
    trainer = PPOTrainer(tiny_scenario, config, seed=0)
    before = _agreement(trainer, tiny_scenario)
    caplog.set_level("INFO", logger="policy.train.ppo")
    for _ in range(12):
        assert trainer.imitating
        result = trainer.iterate()
        assert np.isfinite(result.losses["policy_loss"])
    assert not trainer.imitating
    assert any("imitation of lawnmower ends" in m for m in caplog.messages)
    after = _agreement(trainer, tiny_scenario)
    assert after >= 0.8 and after > before + 0.3, (before, after)
    # PPO from here: the rollouts are the policy's own
    result = trainer.iterate()
    assert np.isfinite(result.losses["policy_loss"]) and trainer.uav_steps == 13 * steps_per_iteration


def test_imitation_options_are_checked() -> None:
    with pytest.raises(ValueError, match="--imitate-uav-steps needs --imitate"):
        TrainConfig("paper", Path("o"), imitate_uav_steps=1000)
    with pytest.raises(ValueError, match="--imitate must be one of"):
        TrainConfig("paper", Path("o"), imitate="random")
    with pytest.raises(ValueError, match="cannot be combined with --ray"):
        TrainConfig("paper", Path("o"), imitate="lawnmower", ray="local")
    with pytest.raises(ValueError, match="is an option of --algo ppo"):
        TrainConfig("paper", Path("o"), algo="paper", imitate="lawnmower")
    given = TrainConfig("paper", Path("o"), imitate="bayes-search").hyper_parameters()
    assert given["imitate"] == "bayes-search" and given["imitate_uav_steps"] == 5_000_000
    with pytest.raises(ValueError, match="give both or neither"):
        PPOConfig(imitate="lawnmower")
