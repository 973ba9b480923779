"""Torch policy and value networks: small tanh MLPs, shared or one per UAV.

Observations arrive as ``(B, U, D)``: B batch rows (environments), U UAVs, D the observation
layout's dimension. Two parameter layouts:

* shared (the fast trainer): one MLP for every UAV, fed the observation with a one-hot agent
  index appended (``D + U`` inputs), so UAVs can still specialise.
* per agent (``--algo paper``, the paper's distributed setting): U independent MLPs. They are
  stored stacked, weights ``(U, in, out)``, and evaluated with one einsum; no parameter is
  shared, and each UAV's loss only reaches its own slice.

The agent index is never built as a one-hot tensor: its inputs' weight rows (the last U rows
of the first layer) are added to each UAV's first-layer output instead, the same product
without a (B, U, U) one-hot, its concatenation, or U more columns in the largest matrix
product. Hidden layers use :func:`policy.train.activation.tanh` (or relu).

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
from policy.train.activation import activation_fn

__all__ = ["ActingNet", "NetworkSpec", "PolicyNet", "StackedMLP", "ValueNet", "export_arrays", "import_arrays"]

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
        self.sigmoid_form = activation == "tanh"
        self.activation = torch.sigmoid if self.sigmoid_form else activation_fn(activation)
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for i, (fan_in, fan_out) in enumerate(itertools.pairwise(sizes)):
            gain = out_gain if i == len(sizes) - 2 else math.sqrt(2.0)
            weight = torch.empty(n_stacks, fan_in, fan_out)
            for s in range(n_stacks):
                nn.init.orthogonal_(weight[s], gain=gain)
            self.weights.append(nn.Parameter(weight))
            self.biases.append(nn.Parameter(torch.zeros(n_stacks, fan_out)))

    def effective_layers(self) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """Each layer's (weight (S, in, out), bias (S, out)) as :meth:`forward` multiplies them.

        relu: the parameters. tanh, in its sigmoid form: a hidden layer outputs
        ``s = sigmoid(2 z) = (tanh(z) + 1) / 2`` instead of ``tanh(z)`` (one fast elementwise
        pass forward and one back, where torch's float32 tanh is about three times slower), so
        its weight and bias are doubled, and the layer after it, whose input is ``2 s - 1``,
        multiplies ``s`` by ``2 W`` and adds ``b - sum_in W``. The same function of the input
        (float32 rounding apart); the parameters, their gradients and the export are the tanh
        network's.
        """
        pairs = list(zip(self.weights, self.biases, strict=True))
        if not self.sigmoid_form:
            return pairs
        last = len(pairs) - 1
        layers = []
        for i, (weight, bias) in enumerate(pairs):
            w, b = weight, bias
            if i > 0:  # the input is 2 s - 1
                w, b = w * 2.0, b - weight.sum(dim=-2)
            if i < last:  # sigmoid(2 z)
                w, b = w * 2.0, b * 2.0
            layers.append((w, b))
        return layers

    def forward(self, x: torch.Tensor, index_inputs: int = 0) -> torch.Tensor:
        """x (B, U, in - index_inputs) -> (B, U, out).

        index_inputs: with one shared stack, how many of the first layer's inputs are a one-hot
        agent index (U of them, after the observation): x omits them and UAV u gets row u of
        their weights added to its first-layer output, which is what the one-hot would add. x
        may then be (B, 1, in - U), one input every UAV shares (a central critic's), multiplied
        once and broadcast to the U UAVs.
        """
        shared = self.n_stacks == 1
        if index_inputs and (not shared or x.shape[-2] not in (1, index_inputs)):
            raise ValueError(f"an agent index of {index_inputs} inputs needs one shared stack and "
                             f"{index_inputs} UAVs, got {self.n_stacks} stacks and input {tuple(x.shape)}")
        layers = self.effective_layers()
        for i, (weight, bias) in enumerate(layers):
            if not shared:
                x = torch.einsum("bui,uio->buo", x, weight) + bias
            elif i == 0 and index_inputs:
                x = first_layer_with_index(x, weight[0], bias[0], index_inputs)
            else:
                x = dense(x, weight[0], bias[0])
            if i < len(layers) - 1:
                x = self.activation(x)
        return x


def dense(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
    """x (..., in) @ weight (in, out) + bias (out,) as one fused product over the flattened rows."""
    return torch.addmm(bias, x.reshape(-1, x.shape[-1]), weight).reshape(*x.shape[:-1], weight.shape[-1])


def first_layer_with_index(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor, n_index: int) -> torch.Tensor:
    """A first layer whose last ``n_index`` inputs are a one-hot agent index: x (B, U or 1, in -
    n_index), weight (in, out), bias (out,) -> (B, n_index, out), UAV u's index row added."""
    product, agent_bias = torch.matmul(x, weight[:-n_index]), bias + weight[-n_index:]
    return product.add_(agent_bias) if product.shape[-2] == n_index else product + agent_bias


class PolicyNet(nn.Module):
    """pi(a | o): logits (discrete) or the Gaussian mean (continuous) from (B, U, D) obs."""

    def __init__(self, spec: NetworkSpec) -> None:
        super().__init__()
        self.spec = spec
        sizes = [spec.input_dim, *spec.hidden, spec.output_dim]
        self.body = StackedMLP(sizes, spec.n_stacks, spec.activation, out_gain=0.01)
        if spec.n_actions is None:
            self.log_std = nn.Parameter(torch.full((spec.n_stacks, 3), -0.5))

    def _check(self, obs: torch.Tensor) -> None:
        if obs.ndim != 3 or obs.shape[1] != self.spec.n_agents or obs.shape[2] != self.spec.obs_dim:
            raise ValueError(f"policy expects obs of shape (B, {self.spec.n_agents}, {self.spec.obs_dim}), "
                             f"got {tuple(obs.shape)}")

    def net_input(self, obs: torch.Tensor) -> torch.Tensor:
        """(B, U, D) observations -> (B, U, input_dim): the input the exported arrays multiply
        (with the one-hot agent index appended; :meth:`forward` does not build it)."""
        self._check(obs)
        if self.spec.uses_agent_index:
            eye = agent_one_hot(obs.shape[0], self.spec.n_agents, obs.device).to(obs.dtype)
            obs = torch.cat([obs, eye], dim=-1)
        return obs

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """(B, U, D) -> (B, U, n_actions) logits, or (B, U, 3) mean velocity."""
        self._check(obs)
        return self.body(obs, index_inputs=self.spec.n_agents if self.spec.uses_agent_index else 0)

    def distribution(self, obs: torch.Tensor) -> torch.distributions.Distribution:
        """The action distribution per (row, UAV); log_prob gives (B, U)."""
        return self.distribution_of(self.forward(obs))

    def distribution_of(self, out: torch.Tensor) -> torch.distributions.Distribution:
        """The action distribution of :meth:`forward`'s output (B, U, out)."""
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
        if self.central:  # one input all UAVs share: multiplied once (StackedMLP.forward)
            obs = obs.reshape(batch, 1, -1)
        return self.body(obs, index_inputs=n_agents).squeeze(-1)


class ActingNet:
    """The policy and its local critic as one MLP, for acting (no gradient): their first layers
    read the same (B, U, D) observation, so they are one product twice as wide; the layers
    after are block-diagonal, and the last gives the policy's outputs and the value side by side.
    One small product per layer instead of two halves the fixed cost per call of a rollout step.
    Built from the parameters as they are: build it again after they change.
    """

    def __init__(self, policy: PolicyNet, critic: ValueNet) -> None:
        if not ActingNet.fits(policy, critic):
            raise ValueError("ActingNet needs a shared policy with an agent index and a local critic of its shape")
        self.n_out = policy.spec.output_dim
        self.n_index = policy.spec.n_agents
        self.activation = policy.body.activation
        self.layers: list[tuple[torch.Tensor, torch.Tensor]] = []
        with torch.no_grad():
            pairs = zip(policy.body.effective_layers(), critic.body.effective_layers(), strict=True)
            for i, ((pw, pb), (cw, cb)) in enumerate(pairs):
                weight = torch.cat([pw[0], cw[0]], dim=1) if i == 0 else torch.block_diag(pw[0], cw[0])
                self.layers.append((weight, torch.cat([pb[0], cb[0]])))

    @staticmethod
    def fits(policy: PolicyNet, critic: ValueNet) -> bool:
        """Whether the two can act as one: one shared policy stack with an agent index, a
        critic on each UAV's own observation, the same layer count and activation."""
        return (policy.spec.uses_agent_index and policy.body.n_stacks == 1 and not critic.central
                and len(policy.body.weights) == len(critic.body.weights)
                and policy.body.sigmoid_form == critic.body.sigmoid_form
                and policy.body.activation is critic.body.activation)

    def __call__(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """obs (B, U, D) -> (policy output (B, U, out), values (B, U)), as PolicyNet and ValueNet give."""
        x = obs
        for i, (weight, bias) in enumerate(self.layers):
            x = first_layer_with_index(x, weight, bias, self.n_index) if i == 0 else dense(x, weight, bias)
            if i < len(self.layers) - 1:
                x = self.activation(x)
        return x[..., :self.n_out], x[..., self.n_out]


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
