"""A ``.npz`` policy artifact as an ONNX model (torch's exporter), for ``swarmsearch export``.

The exported graph is the numpy runtime's forward pass (:mod:`policy.runtime.numpy_runtime`)
written in torch from the artifact's own arrays and computed in float64 inside the graph (inputs
and outputs float32), so the two agree to float32 rounding of the outputs:
observation normalisation and clipping, then the memoryless MLP (the one-hot agent index for
shared networks, UAV i's own weights for per-agent ones) or the recurrent actor (peer pooling,
encoder, GRU cell, head). Its inputs and outputs are those of
:mod:`policy.runtime.onnx_policy` (``obs``, optional ``agent_index``, ``state_in`` ->
``logits``, ``state_out``, ``log_std``); the :class:`~policy.runtime.contract.PolicyContract`
goes into the model's ``metadata_props``.
"""

from __future__ import annotations

import dataclasses
import logging
import warnings
from pathlib import Path

import numpy as np
import torch
from torch import nn

from policy.runtime.numpy_runtime import PolicyRuntime
from policy.runtime.onnx_policy import (
    INPUT_AGENT,
    INPUT_OBS,
    INPUT_STATE,
    OUTPUT_LOG_STD,
    OUTPUT_LOGITS,
    OUTPUT_STATE,
    write_contract_metadata,
)

log = logging.getLogger(__name__)


def _tensor(array: np.ndarray) -> torch.Tensor:
    """Weights in float64, as the numpy runtime computes (float32 would differ by ~3e-5)."""
    return torch.as_tensor(np.asarray(array, np.float64))


class _Normalize(nn.Module):
    mean: torch.Tensor  # buffers registered in __init__
    std: torch.Tensor

    def __init__(self, runtime: PolicyRuntime) -> None:
        super().__init__()
        art = runtime.artifact
        self.register_buffer("mean", _tensor(art.obs_mean))
        self.register_buffer("std", _tensor(art.obs_std))
        self.clip = float(art.obs_clip)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """float32 (N, D) -> float64, rounded through float32 after clipping as normalize() does."""
        x = torch.clamp((obs.to(torch.float64) - self.mean) / self.std, -self.clip, self.clip)
        return x.to(torch.float32).to(torch.float64)


class MlpExport(nn.Module):
    """(obs (N, D), agent_index (N,)) -> logits (N, out) [, log_std (N, 3)]: the memoryless net."""

    def __init__(self, runtime: PolicyRuntime) -> None:
        super().__init__()
        spec, w = runtime.spec, runtime.artifact.weights
        self.spec = spec
        self.normalize = _Normalize(runtime)
        n_layers = len(spec.hidden) + 1
        self.weights = nn.ParameterList([nn.Parameter(_tensor(w[f"layer{i}.weight"]), requires_grad=False)
                                         for i in range(n_layers)])
        self.biases = nn.ParameterList([nn.Parameter(_tensor(w[f"layer{i}.bias"]), requires_grad=False)
                                        for i in range(n_layers)])
        self.stacked = [w[f"layer{i}.weight"].shape[0] > 1 for i in range(n_layers)]
        self.log_std = None if "log_std" not in w else nn.Parameter(_tensor(w["log_std"]), requires_grad=False)
        self.log_std_stacked = "log_std" in w and w["log_std"].shape[0] > 1
        self.relu = spec.activation == "relu"

    @property
    def needs_agent_index(self) -> bool:
        return self.spec.uses_agent_index or self.spec.n_stacks > 1

    def forward(self, obs: torch.Tensor, agent_index: torch.Tensor) -> tuple[torch.Tensor, ...]:
        x = self.normalize(obs)
        if self.spec.uses_agent_index:
            x = torch.cat([x, nn.functional.one_hot(agent_index, self.spec.n_agents).to(x.dtype)], dim=-1)
        last = len(self.weights) - 1
        for i, (weight, bias) in enumerate(zip(self.weights, self.biases, strict=True)):
            if not self.stacked[i]:
                x = x @ weight[0] + bias[0]
            else:
                x = torch.bmm(x.unsqueeze(1), weight[agent_index]).squeeze(1) + bias[agent_index]
            if i < last:
                x = torch.relu(x) if self.relu else torch.tanh(x)
        if self.log_std is None:
            return (x.to(torch.float32),)
        log_std = self.log_std[agent_index] if self.log_std_stacked else self.log_std[0].expand_as(x)
        return x.to(torch.float32), log_std.to(torch.float32)


class RecurrentExport(nn.Module):
    """(obs (N, D), state_in (N, H)) -> (logits (N, out), state_out (N, H)) [, log_std]: the
    numpy runtime's ``_RecurrentForward`` in torch."""

    def __init__(self, runtime: PolicyRuntime) -> None:
        super().__init__()
        spec, w = runtime.spec, runtime.artifact.weights
        self.spec = spec
        self.normalize = _Normalize(runtime)
        self.w = nn.ParameterDict({k.replace(".", "_"): nn.Parameter(_tensor(v), requires_grad=False)
                                   for k, v in w.items()})
        self.relu = spec.activation == "relu"

    def forward(self, obs: torch.Tensor, state: torch.Tensor) -> tuple[torch.Tensor, ...]:
        spec, w = self.spec, self.w
        x = self.normalize(obs)
        lo, hi = spec.peer_offset, spec.peer_offset + spec.peer_width
        slots = x[:, lo:hi].reshape(x.shape[0], spec.peer_slots, spec.peer_features)
        present = slots[..., -1:] > 0.5
        embedded = torch.tanh(slots @ w["peer_weight"] + w["peer_bias"])
        weight = present.to(x.dtype)
        count = weight.sum(dim=-2)
        mean = (embedded * weight).sum(dim=-2) / torch.clamp(count, min=1.0)
        peak = torch.where(present, embedded, torch.full_like(embedded, -torch.inf)).amax(dim=-2)
        peak = torch.where(count > 0, peak, torch.zeros_like(peak))
        h = torch.cat([x[:, :lo], x[:, hi:], mean, peak], dim=-1)
        for i in range(len(spec.hidden)):
            h = h @ w[f"enc{i}_weight"] + w[f"enc{i}_bias"]
            h = torch.relu(h) if self.relu else torch.tanh(h)
        gi = h @ w["gru_weight_ih"].T + w["gru_bias_ih"]
        state = state.to(torch.float64)
        gh = state @ w["gru_weight_hh"].T + w["gru_bias_hh"]
        n_units = spec.memory_dim
        r = torch.sigmoid(gi[:, :n_units] + gh[:, :n_units])
        z = torch.sigmoid(gi[:, n_units:2 * n_units] + gh[:, n_units:2 * n_units])
        n = torch.tanh(gi[:, 2 * n_units:] + r * gh[:, 2 * n_units:])
        new_state = (1.0 - z) * n + z * state
        out = new_state @ w["head_weight"] + w["head_bias"]
        out, new_state = out.to(torch.float32), new_state.to(torch.float32)
        if "log_std" not in w:
            return out, new_state
        return out, new_state, w["log_std"][0].expand_as(out).to(torch.float32)


def export_onnx(runtime: PolicyRuntime, out_path: str | Path, opset: int = 17) -> Path:
    """Write ``runtime``'s policy to ``out_path`` as ONNX with its contract in metadata_props."""
    out_path = Path(out_path)
    spec, dim = runtime.spec, runtime.obs_dim
    obs = torch.zeros(2, dim)
    continuous = spec.n_actions is None
    if spec.recurrent:
        module: nn.Module = RecurrentExport(runtime).eval()
        args: tuple[torch.Tensor, ...] = (obs, torch.zeros(2, spec.state_dim))
        inputs, outputs = [INPUT_OBS, INPUT_STATE], [OUTPUT_LOGITS, OUTPUT_STATE]
    else:
        mlp = MlpExport(runtime).eval()
        module = mlp if mlp.needs_agent_index else _ObsOnly(mlp)
        args = (obs, torch.zeros(2, dtype=torch.int64)) if mlp.needs_agent_index else (obs,)
        inputs = [INPUT_OBS, INPUT_AGENT] if mlp.needs_agent_index else [INPUT_OBS]
        outputs = [OUTPUT_LOGITS]
    if continuous:
        outputs.append(OUTPUT_LOG_STD)
    dynamic = {name: {0: "batch"} for name in inputs + outputs}
    out_path.parent.mkdir(parents=True, exist_ok=True)
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # the TorchScript exporter's own notices
        torch.onnx.export(module, args, str(out_path), input_names=inputs, output_names=outputs,
                          dynamic_axes=dynamic, opset_version=opset, dynamo=False)
    contract = dataclasses.replace(runtime.contract, source="onnx")
    write_contract_metadata(out_path, contract)
    log.info("wrote %s (%s)", out_path, ", ".join(f"{k}={v}" for k, v in contract.as_metadata().items()))
    return out_path


class _ObsOnly(nn.Module):
    """A shared network without agent index: the model takes ``obs`` alone."""

    def __init__(self, mlp: MlpExport) -> None:
        super().__init__()
        self.mlp = mlp

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, ...]:
        return self.mlp(obs, torch.zeros(obs.shape[0], dtype=torch.int64))


def max_export_error(runtime: PolicyRuntime, model: object, n_samples: int = 256, seed: int = 0,
                     sequence_length: int = 8) -> float:
    """Largest |ONNX - numpy| over the raw outputs (logits or mean, and the state) on random
    observations (``n_samples`` rows, each UAV index in turn), or, for recurrent policies, on
    ``n_samples // sequence_length`` random sequences of ``sequence_length`` steps from zeros.
    ``model`` is an :class:`~policy.runtime.onnx_policy.OnnxPolicy`."""
    session = model.session  # type: ignore[attr-defined]
    rng = np.random.default_rng(seed)
    spec = runtime.spec
    scale = np.asarray(runtime.artifact.obs_std, np.float64) * 2.0
    centre = np.asarray(runtime.artifact.obs_mean, np.float64)
    if spec.recurrent:
        batch = max(1, n_samples // sequence_length)
        state_np = runtime.initial_state((batch,)).astype(np.float64)
        state_onnx = np.zeros((batch, spec.state_dim), np.float32)
        recurrent = runtime._recurrent
        assert recurrent is not None  # a recurrent spec's runtime carries its GRU forward
        worst = 0.0
        for _ in range(sequence_length):
            obs = (centre + scale * rng.standard_normal((batch, spec.obs_dim))).astype(np.float32)
            x = _normalized(runtime, obs)
            ref_out, state_np = recurrent(x, state_np)
            got_out, state_onnx = session.run([OUTPUT_LOGITS, OUTPUT_STATE], {INPUT_OBS: obs, INPUT_STATE: state_onnx})
            worst = max(worst, float(np.abs(ref_out - got_out).max()), float(np.abs(state_np - state_onnx).max()))
        return worst
    obs = (centre + scale * rng.standard_normal((n_samples, spec.obs_dim))).astype(np.float32)
    agents = np.arange(n_samples, dtype=np.int64) % spec.n_agents
    ref = np.stack([runtime.logits(o, agent_index=int(i)) for o, i in zip(obs, agents, strict=True)])
    feed: dict[str, np.ndarray] = {INPUT_OBS: obs}
    if INPUT_AGENT in {arg.name for arg in session.get_inputs()}:
        feed[INPUT_AGENT] = agents
    got = session.run([OUTPUT_LOGITS], feed)[0]
    return float(np.abs(ref - got).max())


def _normalized(runtime: PolicyRuntime, obs: np.ndarray) -> np.ndarray:
    from policy.runtime.normalization import normalize

    art = runtime.artifact
    return normalize(obs, art.obs_mean, art.obs_std, art.obs_clip).astype(np.float64)
