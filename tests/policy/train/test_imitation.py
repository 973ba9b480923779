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


def test_the_hand_over_gives_the_policy_a_growing_share_of_each_episode(tiny_scenario) -> None:
    """Jump-start hand-over: the expert flies each episode's first h steps, h falling from the
    time limit to 0 over the hand-over; the rollout marks the expert's decisions."""
    per_iteration = 8 * 32 * tiny_scenario.n_uav
    config = PPOConfig(n_envs=8, n_steps=32, hidden=(16,), imitate="lawnmower", imitate_uav_steps=per_iteration,
                       imitate_handover_uav_steps=4 * per_iteration)
    trainer = PPOTrainer(tiny_scenario, config, seed=0)
    limit = tiny_scenario.episode.time_limit_steps
    shares, horizons = [], []
    for _ in range(6):
        imitating, handing_over = trainer.imitating, trainer.handing_over
        horizons.append(trainer._expert_steps() if imitating or handing_over else 0)
        buf, _ = trainer.collect_rollout()
        trainer.update_from(buf)
        trainer.uav_steps += per_iteration
        shares.append(float(buf["expert"].mean()) if "expert" in buf else 0.0)
        if handing_over:  # the expert's rows are exactly the episodes' first h steps, for every UAV
            assert (buf["expert"] == buf["expert"][..., :1]).all()
    assert horizons[0] > limit, "imitating: the expert flies every step"
    assert horizons[1:5] == [int(np.ceil(limit * f)) for f in (1.0, 0.75, 0.5, 0.25)]
    assert shares[0] == 1.0 and 1.0 >= shares[1] > shares[2] > shares[3] > shares[4] > 0.0
    assert shares[5] == 0.0 and not trainer.imitating and not trainer.handing_over


def test_hand_over_option_needs_imitate() -> None:
    with pytest.raises(ValueError, match="--imitate-handover needs --imitate"):
        TrainConfig("paper", Path("o"), imitate_handover_uav_steps=1000)
    with pytest.raises(ValueError, match="--imitate-handover must be >= 1"):
        TrainConfig("paper", Path("o"), imitate="lawnmower", imitate_handover_uav_steps=0)
