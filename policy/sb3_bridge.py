"""Stable-Baselines3 on the search task, and its policy out as ONNX for the agents.

:class:`SB3VecEnv` presents :class:`sim.gymnasium_env.SearchVectorEnv` (one sub-env per UAV
of each world) as an SB3 ``VecEnv``, so ``PPO("MlpPolicy", SB3VecEnv(venv))`` trains one
network shared by every UAV on raw observations. SB3 2.x takes its own ``VecEnv`` class, not
Gymnasium's vector envs; this adapter is the whole of the glue. Episode ends are SB3 ``dones``;
truncations are reported as ends without a terminal observation (the env gives none), so PPO
does not bootstrap at ``max_steps``.

:func:`export_sb3_policy` writes the actor (features -> ``mlp_extractor.forward_actor`` ->
``action_net``: the logits, or the Gaussian mean) with torch's ONNX exporter, in the interface
of :mod:`policy.runtime.onnx_policy` (``obs`` -> ``logits``), and puts the policy contract for
the scenario into its metadata (any team size, memoryless). Needs torch, SB3 and onnx (the
``train`` and ``dev`` extras); the agents that fly the model need only onnxruntime.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.vec_env.base_vec_env import VecEnv
from torch import nn

from policy.runtime.contract import PolicyContract
from policy.runtime.onnx_policy import INPUT_OBS, OUTPUT_LOGITS, write_contract_metadata
from sim.gymnasium_env import SearchVectorEnv
from sim.scenario import Scenario


class SB3VecEnv(VecEnv):
    """A :class:`SearchVectorEnv` as an SB3 ``VecEnv`` (see the module docstring)."""

    def __init__(self, venv: SearchVectorEnv) -> None:
        self.venv = venv
        self._actions: np.ndarray | None = None
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)

    def reset(self) -> np.ndarray:
        seed = self._seeds[0] if self._seeds and self._seeds[0] is not None else None
        self._reset_seeds()
        return self.venv.reset(seed=seed)[0]

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        obs, reward, terminated, truncated, _ = self.venv.step(self._actions)
        return obs, reward, terminated | truncated, [{} for _ in range(self.num_envs)]

    def close(self) -> None:
        return None

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [getattr(self.venv, attr_name)] * len(list(self._get_indices(indices)))

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *args: Any, indices: Any = None, **kwargs: Any) -> list[Any]:
        return [getattr(self.venv, method_name)(*args, **kwargs)] * len(list(self._get_indices(indices)))

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False] * len(list(self._get_indices(indices)))


class _Actor(nn.Module):
    """obs (N, D) -> logits (N, n_actions) or mean (N, 3): the SB3 policy's deterministic head."""

    def __init__(self, policy: Any) -> None:
        super().__init__()
        self.policy = policy

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        features = self.policy.extract_features(obs, self.policy.pi_features_extractor)
        return self.policy.action_net(self.policy.mlp_extractor.forward_actor(features))


def export_sb3_policy(model: Any, scenario: Scenario, out_path: str | Path,
                      recommended_mode: str = "sampled") -> Path:
    """Write ``model``'s (an SB3 ``PPO``/``A2C`` with an MLP policy) actor to ``out_path`` as ONNX
    with the contract of ``scenario`` in its metadata (layout, obs size, action set; state_dim 0)."""
    from sim.actions import action_set_for
    from sim.observation import OBS_LAYOUT_VERSION, observation_layout

    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    actor = _Actor(model.policy).to("cpu").eval()
    dim = observation_layout(scenario).dim
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.onnx.export(actor, (torch.zeros(2, dim),), str(out_path), input_names=[INPUT_OBS],
                          output_names=[OUTPUT_LOGITS], dynamic_axes={INPUT_OBS: {0: "batch"},
                                                                      OUTPUT_LOGITS: {0: "batch"}},
                          opset_version=17, dynamo=False)
    action_set = action_set_for(scenario.uav.action_set)
    contract = PolicyContract(layout_version=OBS_LAYOUT_VERSION, obs_dim=dim, action_set=action_set.name,
                              n_actions=action_set.n, n_agents=None, state_dim=0,
                              recommended_mode=recommended_mode, source="onnx")
    return write_contract_metadata(out_path, contract)
