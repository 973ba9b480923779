"""The faster PPO internals (issue 16) compute what the plain ones do: the fused acting network,
the sigmoid form of tanh layers, the chunked minibatch, the threads of the update; and seeded
runs repeat exactly whatever the update's thread count."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from policy.runtime.spec import NetworkSpec
from policy.train.network import ActingNet, PolicyNet, ValueNet
from policy.train.ppo import LossWeights, PPOConfig, PPOTrainer

SPEC = NetworkSpec(obs_dim=11, n_agents=3, n_actions=5, hidden=(16, 8))


def _perturbed(module: torch.nn.Module, seed: int) -> torch.nn.Module:
    """Trained-looking parameters: every one moved off its initial value (biases off zero)."""
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for param in module.parameters():
            param.add_(0.2 * torch.randn(param.shape, generator=gen))
    return module


def _plain_tanh_mlp(net: PolicyNet | ValueNet, obs: torch.Tensor) -> torch.Tensor:
    """The network as its exported arrays define it: the one-hot appended, tanh hidden layers."""
    batch, n_agents, _ = obs.shape
    x = obs.reshape(batch, 1, -1).expand(batch, n_agents, -1) if getattr(net, "central", False) else obs
    x = torch.cat([x, torch.eye(n_agents).expand(batch, n_agents, n_agents)], dim=-1).double()
    layers = list(zip(net.body.weights, net.body.biases, strict=True))
    for i, (weight, bias) in enumerate(layers):
        x = x @ weight[0].double() + bias[0].double()
        if i < len(layers) - 1:
            x = torch.tanh(x)
    return x


@pytest.mark.parametrize("central", [False, True])
def test_the_networks_compute_the_plain_tanh_mlp_of_their_arrays(central: bool) -> None:
    policy = _perturbed(PolicyNet(SPEC), 1)
    critic = _perturbed(ValueNet(SPEC, central=central), 2)
    obs = torch.randn(40, SPEC.n_agents, SPEC.obs_dim, generator=torch.Generator().manual_seed(3))
    with torch.no_grad():
        torch.testing.assert_close(policy(obs).double(), _plain_tanh_mlp(policy, obs), atol=2e-6, rtol=0)
        torch.testing.assert_close(critic(obs).double(), _plain_tanh_mlp(critic, obs)[..., 0], atol=2e-6, rtol=0)


def test_the_fused_acting_network_gives_the_policy_and_the_critic() -> None:
    policy, critic = _perturbed(PolicyNet(SPEC), 1), _perturbed(ValueNet(SPEC), 2)
    assert ActingNet.fits(policy, critic) and not ActingNet.fits(policy, ValueNet(SPEC, central=True))
    obs = torch.randn(40, SPEC.n_agents, SPEC.obs_dim, generator=torch.Generator().manual_seed(3))
    with torch.inference_mode():
        out, values = ActingNet(policy, critic)(obs)
        torch.testing.assert_close(out, policy(obs), atol=1e-6, rtol=0)
        torch.testing.assert_close(values, critic(obs), atol=1e-6, rtol=0)


def _trainer(scenario, **config) -> PPOTrainer:
    return PPOTrainer(scenario, PPOConfig(n_envs=8, n_steps=16, minibatches=1, epochs=2, **config), seed=3)


def _gradient(trainer: PPOTrainer, buf: dict) -> list[torch.Tensor]:
    tensors = trainer._rollout_tensors(buf)
    idx = torch.arange(tensors["obs"].shape[0])
    trainer._minibatch_backward(tensors, idx, LossWeights(entropy=0.01, advice=0.0))
    return [p.grad.clone() for p in [*trainer.policy.parameters(), *trainer.critic.parameters()]]


def test_a_minibatch_in_chunks_has_the_gradient_of_the_whole(tiny_scenario) -> None:
    trainer = _trainer(tiny_scenario)
    buf, _ = trainer._rollout()
    trainer.update_chunk_samples = None
    whole = _gradient(trainer, buf)
    trainer.update_chunk_samples = 7 * tiny_scenario.n_uav  # 7 rows a chunk: a remainder chunk too
    assert len(trainer._chunks(torch.arange(8 * 16))) == 19
    for chunked, full in zip(_gradient(trainer, buf), whole, strict=True):  # float32 sums in another order
        assert (chunked - full).abs().max() <= 1e-4 * full.abs().max() + 1e-7


def test_seeded_runs_repeat_exactly_with_any_number_of_update_threads(tiny_scenario) -> None:
    weights = []
    for threads in (1, 2, 1):
        trainer = _trainer(tiny_scenario)
        trainer.update_chunk_samples = 16 * tiny_scenario.n_uav  # 8 chunks for the threads to share
        trainer.update_threads = threads
        losses = [trainer.iterate().losses for _ in range(2)]
        weights.append((np.concatenate([p.detach().numpy().ravel() for p in trainer.policy.parameters()]), losses))
    assert np.array_equal(weights[0][0], weights[1][0]) and weights[0][1] == weights[1][1]
    assert np.array_equal(weights[0][0], weights[2][0])
