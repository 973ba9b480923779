"""Torch policy and value networks: small tanh MLPs, shared or one per UAV.

Observations arrive as ``(B, U, D)``: B batch rows (environments), U UAVs, D the observation
layout's dimension. Two parameter layouts:

* shared (the fast trainer): one MLP for every UAV, fed the observation with a one-hot agent
  index appended (``D + U`` inputs), so UAVs can still specialise.
* per agent (``--algo paper``, the paper's distributed setting): U independent MLPs. They are
  stored stacked, weights ``(U, in, out)``, and evaluated with one einsum; no parameter is
  shared, and each UAV's loss only reaches its own slice.

The same arrays, exported by :func:`export_arrays`, drive the numpy runtime
(:mod:`policy.runtime.numpy_runtime`), which must reproduce :meth:`PolicyNet.forward` to 1e-5.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import torch
from torch import nn

from policy.runtime.spec import NetworkSpec

__all__ = ["NetworkSpec", "PolicyNet", "StackedMLP", "ValueNet", "export_arrays", "import_arrays"]

def agent_one_hot(batch: int, n_agents: int, device: torch.device | str = "cpu") -> torch.Tensor:
    """(batch, n_agents, n_agents) one-hot agent index rows."""
    return torch.eye(n_agents, device=device).expand(batch, n_agents, n_agents)


class StackedMLP(nn.Module):
    """``n_stacks`` independent MLPs; input (B, U, in) -> output (B, U, out).

    With n_stacks == 1 every agent uses the one MLP; with n_stacks == U agent u uses MLP u.
    Layer l holds ``weight_l`` (n_stacks, in, out) and ``bias_l`` (n_stacks, out).
    """

    def __init__(self, sizes: list[int], n_stacks: int, activation: str, out_gain: float) -> None:
        super().__init__()
        self.n_stacks = n_stacks
        self.activation = torch.tanh if activation == "tanh" else torch.relu
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for i, (fan_in, fan_out) in enumerate(itertools.pairwise(sizes)):
            gain = out_gain if i == len(sizes) - 2 else math.sqrt(2.0)
            weight = torch.empty(n_stacks, fan_in, fan_out)
            for s in range(n_stacks):
                nn.init.orthogonal_(weight[s], gain=gain)
            self.weights.append(nn.Parameter(weight))
            self.biases.append(nn.Parameter(torch.zeros(n_stacks, fan_out)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        last = len(self.weights) - 1
        for i, (weight, bias) in enumerate(zip(self.weights, self.biases, strict=True)):
            shared = self.n_stacks == 1
            x = x @ weight[0] + bias[0] if shared else torch.einsum("bui,uio->buo", x, weight) + bias
            if i < last:
                x = self.activation(x)
        return x


class PolicyNet(nn.Module):
    """pi(a | o): logits (discrete) or the Gaussian mean (continuous) from (B, U, D) obs."""

    def __init__(self, spec: NetworkSpec) -> None:
        super().__init__()
        self.spec = spec
        sizes = [spec.input_dim, *spec.hidden, spec.output_dim]
        self.body = StackedMLP(sizes, spec.n_stacks, spec.activation, out_gain=0.01)
        if spec.n_actions is None:
            self.log_std = nn.Parameter(torch.full((spec.n_stacks, 3), -0.5))

    def net_input(self, obs: torch.Tensor) -> torch.Tensor:
        """(B, U, D) observations -> (B, U, input_dim) network input."""
        if obs.ndim != 3 or obs.shape[1] != self.spec.n_agents or obs.shape[2] != self.spec.obs_dim:
            raise ValueError(f"policy expects obs of shape (B, {self.spec.n_agents}, {self.spec.obs_dim}), "
                             f"got {tuple(obs.shape)}")
        if self.spec.uses_agent_index:
            eye = agent_one_hot(obs.shape[0], self.spec.n_agents, obs.device).to(obs.dtype)
            obs = torch.cat([obs, eye], dim=-1)
        return obs

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """(B, U, D) -> (B, U, n_actions) logits, or (B, U, 3) mean velocity."""
        return self.body(self.net_input(obs))

    def distribution(self, obs: torch.Tensor) -> torch.distributions.Distribution:
        """The action distribution per (row, UAV); log_prob gives (B, U)."""
        out = self.forward(obs)
        if self.spec.n_actions is not None:
            return torch.distributions.Categorical(logits=out)
        std = torch.exp(self.log_std).expand_as(out) if self.spec.n_stacks > 1 else \
            torch.exp(self.log_std[0]).expand_as(out)
        return torch.distributions.Independent(torch.distributions.Normal(out, std), 1)


class ValueNet(nn.Module):
    """V(o) per UAV, (B, U, D) -> (B, U).

    central=False: from the UAV's own observation (+ agent one-hot), like the policy.
    central=True: a centralised critic that sees every UAV's observation (concatenated,
    D * U values) plus the agent one-hot, as in MAPPO.
    """

    def __init__(self, spec: NetworkSpec, central: bool = False) -> None:
        super().__init__()
        self.spec = spec
        self.central = central
        in_dim = spec.obs_dim * (spec.n_agents if central else 1) + spec.n_agents
        self.body = StackedMLP([in_dim, *spec.hidden, 1], 1, spec.activation, out_gain=1.0)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        batch, n_agents, _ = obs.shape
        if self.central:
            obs = obs.reshape(batch, 1, -1).expand(batch, n_agents, obs.shape[-1] * n_agents)
        eye = agent_one_hot(batch, n_agents, obs.device).to(obs.dtype)
        return self.body(torch.cat([obs, eye], dim=-1)).squeeze(-1)


def export_arrays(policy: PolicyNet) -> dict[str, np.ndarray]:
    """The policy's parameters as float32 numpy arrays named ``layer{l}.weight`` (stacks, in,
    out), ``layer{l}.bias`` (stacks, out) and, for continuous policies, ``log_std`` (stacks, 3)."""
    out = {}
    for i, (weight, bias) in enumerate(zip(policy.body.weights, policy.body.biases, strict=True)):
        out[f"layer{i}.weight"] = weight.detach().cpu().float().numpy().copy()
        out[f"layer{i}.bias"] = bias.detach().cpu().float().numpy().copy()
    if policy.spec.n_actions is None:
        out["log_std"] = policy.log_std.detach().cpu().float().numpy().copy()
    return out


def import_arrays(policy: PolicyNet, arrays: dict) -> None:
    """Load arrays produced by :func:`export_arrays` back into ``policy`` (shapes checked)."""
    with torch.no_grad():
        for i, (weight, bias) in enumerate(zip(policy.body.weights, policy.body.biases, strict=True)):
            for name, param in ((f"layer{i}.weight", weight), (f"layer{i}.bias", bias)):
                value = torch.as_tensor(arrays[name])
                if tuple(value.shape) != tuple(param.shape):
                    raise ValueError(f"{name}: shape {tuple(value.shape)} != {tuple(param.shape)}")
                param.copy_(value)
        if policy.spec.n_actions is None:
            policy.log_std.copy_(torch.as_tensor(arrays["log_std"]))
