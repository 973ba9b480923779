"""PPO with an advisor (``--advisor``, ``--advice-coef``): the advisor's action joins each UAV's
observation, the advice prior teaches the policy to follow it, the artifact records it, and a
resumed run repeats the straight one (the advisor's plan is in the checkpoint)."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest
import torch

from policy.advice import AdvisedEnv
from policy.runtime.artifact import load_artifact
from policy.train.api import train
from policy.train.config import TrainConfig
from policy.train.ppo import PPOConfig, PPOTrainer
from sim.env import SearchEnv
from sim.observation import observation_layout


def _advice_agreement(trainer: PPOTrainer, scenario, steps: int = 60) -> float:
    """Share of the decisions where the policy's most probable action is its advice, flying its
    own greedy actions in a fresh seeded batch of advised worlds."""
    env = AdvisedEnv(SearchEnv(scenario, n_envs=16, seed=123), "lawnmower")
    obs = env.reset()
    same, total = 0, 0
    for _ in range(steps):
        with torch.inference_mode():
            chosen = trainer.policy(torch.as_tensor(trainer._normalized(obs, update=False))).argmax(dim=-1).numpy()
        active = env.state.uav_active
        same += int((chosen == env.advice.last_actions)[active].sum())
        total += int(active.sum())
        obs = env.step(chosen)[0]
    return same / total


def test_the_advice_prior_teaches_ppo_to_follow_its_advisor(tiny_scenario) -> None:
    config = PPOConfig(n_envs=16, n_steps=32, lr=3e-3, hidden=(32,), advisor="lawnmower", advice_coef=1.0)
    trainer = PPOTrainer(tiny_scenario, config, seed=0)
    assert trainer.env.obs_dim == observation_layout(tiny_scenario).dim + trainer.env.action_set.n
    before = _advice_agreement(trainer, tiny_scenario)
    for _ in range(10):
        buf, _ = trainer.collect_rollout()
        assert buf["advice"].shape == buf["actions"].shape
        trainer.update_from(buf)
    after = _advice_agreement(trainer, tiny_scenario)
    assert after >= 0.8 and after > before + 0.3, (before, after)


def _clock():
    counter = itertools.count()
    return lambda: float(next(counter))


def _config(path: Path, out: Path, uav_steps: int, **kw) -> TrainConfig:
    return TrainConfig(scenario=str(path), out=out, device="cpu", uav_steps=uav_steps, n_envs=4, n_steps=8,
                       hidden=(16,), eval_episodes=4, checkpoint_every_s=0.0, advisor="lawnmower", advice_coef=0.5,
                       **kw)


def test_an_advised_run_records_its_advisor_and_resumes_exactly(tmp_path: Path, tiny_scenario_path: Path) -> None:
    iteration = 4 * 8 * 2
    straight = train(_config(tiny_scenario_path, tmp_path / "a", 3 * iteration), clock=_clock())
    artifact = load_artifact(straight.artifact_path)
    assert artifact.advisor == "lawnmower" and artifact.header["observation"]["names"][-1] == "advice[4]"
    assert straight.evaluation["episodes"] == 4  # evaluated with its advisor beside it
    train(_config(tiny_scenario_path, tmp_path / "b", iteration), clock=_clock())
    resumed = train(_config(tiny_scenario_path, tmp_path / "b", 3 * iteration, resume=True), clock=_clock())
    for name, weights in artifact.weights.items():
        np.testing.assert_array_equal(weights, load_artifact(resumed.artifact_path).weights[name])


def test_the_advice_prior_anneals_to_its_final_weight_and_weighs_the_loss(tiny_scenario) -> None:
    """``advice_coef_final``: the prior's weight moves linearly over ``anneal_uav_steps`` as the
    entropy coefficient does, then stays; the update's loss carries the weight of the moment."""
    config = PPOConfig(n_envs=4, n_steps=8, hidden=(16,), advisor="lawnmower", advice_coef=0.4,
                       advice_coef_final=0.1, anneal_uav_steps=1000, ent_coef=0.01, ent_coef_final=0.002)
    trainer = PPOTrainer(tiny_scenario, config, seed=0)
    weights = []
    for steps in (0, 500, 1000, 5000):
        trainer.uav_steps = steps
        weights.append(trainer._schedule()[1])
    assert [round(w.advice, 9) for w in weights] == [0.4, 0.25, 0.1, 0.1]
    assert [round(w.entropy, 9) for w in weights] == [0.01, 0.006, 0.002, 0.002]
    fixed = PPOTrainer(tiny_scenario, PPOConfig(n_envs=4, n_steps=8, hidden=(16,), advisor="lawnmower",
                                                advice_coef=0.4, anneal_uav_steps=1000), seed=0)
    fixed.uav_steps = 800
    assert fixed._schedule()[1].advice == 0.4  # no final weight: the prior stays
    buf, _ = trainer.collect_rollout()
    tensors = trainer._rollout_tensors(buf)
    idx = torch.arange(tensors["obs"].shape[0])
    losses = [trainer._minibatch_backward(tensors, idx, weights[0]._replace(advice=a))["loss"] for a in (0.0, 1.0)]
    assert losses[1] > losses[0]  # the cross-entropy to the advice is positive and weighed in


def test_advice_options_are_checked() -> None:
    with pytest.raises(ValueError, match="--advice-coef needs --advisor"):
        TrainConfig("paper", Path("o"), advice_coef=0.5)
    with pytest.raises(ValueError, match="--advisor must be one of"):
        TrainConfig("paper", Path("o"), advisor="random")
    with pytest.raises(ValueError, match="--advisor runs in this process"):
        TrainConfig("paper", Path("o"), advisor="lawnmower", ray="local")
    with pytest.raises(ValueError, match="--advice-coef must be >= 0"):
        TrainConfig("paper", Path("o"), advisor="lawnmower", advice_coef=-1.0)
    with pytest.raises(ValueError, match="needs an advisor"):
        PPOConfig(advice_coef=0.5)
    with pytest.raises(ValueError, match="--advice-coef-final needs --advice-coef > 0"):
        TrainConfig("paper", Path("o"), advisor="lawnmower", advice_coef_final=0.1)
    with pytest.raises(ValueError, match="--advice-coef-final must be >= 0"):
        TrainConfig("paper", Path("o"), advisor="lawnmower", advice_coef=0.2, advice_coef_final=-0.1)
    with pytest.raises(ValueError, match="advice_coef_final must be >= 0 and needs advice_coef > 0"):
        PPOConfig(advisor="lawnmower", advice_coef_final=0.1)


def test_no_agent_index_trains_a_policy_for_any_team_size(tiny_scenario) -> None:
    trainer = PPOTrainer(tiny_scenario, PPOConfig(n_envs=4, n_steps=8, hidden=(16,), agent_index=False), seed=0)
    trainer.iterate()
    exported = trainer.export()
    assert exported.spec.team_size_independent and exported.spec.input_dim == exported.spec.obs_dim
    with pytest.raises(ValueError, match="--no-agent-index is for the memoryless policy"):
        TrainConfig("paper", Path("o"), memory="gru", agent_index=False)
    with pytest.raises(ValueError, match="--no-agent-index is an option of --algo ppo"):
        TrainConfig("paper", Path("o"), algo="paper", agent_index=False)
