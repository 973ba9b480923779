"""One way in for every policy the agent, the swarm launcher and ``swarmsearch eval`` fly.

=======================================  =================================================
``--policy``                             loaded as
=======================================  =================================================
a shipped name (``paper``) or ``*.npz``  :class:`~policy.runtime.numpy_runtime.NumpyPolicy`
                                         over this project's numpy runtime
``*.onnx``                               :class:`~policy.runtime.onnx_policy.OnnxPolicy`
                                         (ONNX Runtime, the ``onnx`` extra)
``python:package.module:factory``        :class:`~policy.runtime.python_policy.GuardedPythonPolicy`
=======================================  =================================================

Each comes back as a :class:`~policy.runtime.contract.DeployablePolicy` whose contract has been
checked against the scenario (observation layout and size, action set and size, team size):
a mismatch raises :class:`~policy.runtime.contract.PolicyContractError` (or the artifact's
:class:`~policy.runtime.artifact.ArtifactError`), both ``ValueError``, before anything is armed.
To add a fourth way in, add a branch to :func:`load_deployable_policy`.

An ``.onnx`` model exported by another trainer, without this project's metadata, is given its
contract by ``contract_fields`` (the command line's ``--policy-meta KEY=VALUE,...``:
:func:`~policy.runtime.contract.parse_contract_fields`); a missing key's error says which
values the scenario needs (:func:`contract_hint`).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from policy.runtime.contract import (
    REQUIRED_FIELDS,
    DeployablePolicy,
    MissingContractKeyError,
    PolicyContract,
    PolicyContractError,
)
from policy.runtime.python_policy import PREFIX as PYTHON_PREFIX
from sim.actions import action_set_for
from sim.observation import OBS_LAYOUT_VERSION, observation_layout
from sim.scenario import Scenario


def policy_kind(spec: str) -> str:
    """``python``, ``onnx`` or ``npz`` for a ``--policy`` value."""
    if spec.startswith(PYTHON_PREFIX):
        return "python"
    return "onnx" if Path(spec).suffix.lower() == ".onnx" else "npz"


def check_policy_fits(policy: DeployablePolicy, scenario: Scenario, what: str) -> None:
    """Raise PolicyContractError naming the first difference between the policy's contract and
    what ``scenario`` needs (the observation this version builds, its action set, its team)."""
    action_set = action_set_for(scenario.uav.action_set)
    policy.contract.check_against(layout_version=OBS_LAYOUT_VERSION, obs_dim=observation_layout(scenario).dim,
                                  action_set=action_set.name, n_actions=action_set.n, n_uav=scenario.n_uav,
                                  what=what)


def scenario_contract(scenario: Scenario, source: str = "python") -> PolicyContract:
    """The memoryless contract that fits ``scenario`` exactly (for in-process policies that do
    not declare one, e.g. scripted searchers flown through the decision path)."""
    action_set = action_set_for(scenario.uav.action_set)
    return PolicyContract(layout_version=OBS_LAYOUT_VERSION, obs_dim=observation_layout(scenario).dim,
                          action_set=action_set.name, n_actions=action_set.n, source=source)


def contract_hint(scenario: Scenario) -> str:
    """The ``--policy-meta`` value of the required fields that ``scenario`` needs, e.g.
    ``layout_version=3,obs_dim=105,action_set=paper5,n_actions=5``."""
    contract = scenario_contract(scenario)
    values = {key: getattr(contract, key) for key in REQUIRED_FIELDS}
    return ",".join(f"{key}={'none' if value is None else value}" for key, value in values.items())


class MemorylessAdapter:
    """An object with the older ``act(obs, greedy, rng, agent_index) -> action`` behind the
    contract (state_dim 0; the contract is the scenario's own)."""

    def __init__(self, inner: Any, contract: PolicyContract) -> None:
        self.inner = inner
        self.contract = contract

    def initial_state(self) -> np.ndarray:
        return np.zeros(0, np.float32)

    def act(self, obs: np.ndarray, state: np.ndarray, *, agent_index: int, greedy: bool = True,
            rng: np.random.Generator | None = None) -> tuple[Any, np.ndarray]:
        return self.inner.act(obs, greedy=greedy, rng=rng, agent_index=agent_index), np.asarray(state, np.float32)


def as_deployable(policy: Any, scenario: Scenario) -> DeployablePolicy:
    """A policy behind the contract: a bare numpy ``PolicyRuntime`` is wrapped in ``NumpyPolicy``,
    a :class:`DeployablePolicy` is returned as it is, and an object with only the older
    ``act(obs, greedy, rng, agent_index)`` gets :class:`MemorylessAdapter` (TypeError otherwise)."""
    from policy.runtime.numpy_runtime import NumpyPolicy, PolicyRuntime

    if isinstance(policy, PolicyRuntime):
        return NumpyPolicy(policy)
    if isinstance(policy, DeployablePolicy) and isinstance(policy.contract, PolicyContract):
        return policy
    if callable(getattr(policy, "act", None)):
        return MemorylessAdapter(policy, scenario_contract(scenario))
    raise TypeError(f"{type(policy).__name__} is not a DeployablePolicy (contract, initial_state(), "
                    "act(obs, state, *, agent_index, greedy, rng))")


def load_deployable_policy(spec: str, scenario: Scenario,
                           contract_fields: Mapping[str, str] | None = None) -> DeployablePolicy:
    """Load ``spec`` (module docstring) and check it against ``scenario``; raises ValueError
    (PolicyContractError or ArtifactError) with one line naming what differs, OSError for an
    unreadable file. ``contract_fields`` (``--policy-meta``) applies to ``.onnx`` models only."""
    kind = policy_kind(spec)
    if contract_fields and kind != "onnx":
        raise PolicyContractError(f"--policy-meta applies to .onnx models only; {spec!r} is a {kind} policy, "
                                  "which declares its own contract")
    if kind == "python":
        from policy.runtime.python_policy import load_python_policy

        policy: DeployablePolicy = load_python_policy(spec, scenario)
    elif kind == "onnx":
        from policy.runtime.onnx_policy import OnnxPolicy

        if not Path(spec).is_file():
            raise PolicyContractError(f"{spec}: no such ONNX model file")
        try:
            policy = OnnxPolicy(spec, contract_fields)
        except MissingContractKeyError as exc:
            raise PolicyContractError(
                f"{exc}; give a model without swarmsearch metadata its contract with --policy-meta "
                f"(scenario '{scenario.name}' needs {contract_hint(scenario)})") from None
    else:
        from policy.runtime.numpy_runtime import NumpyPolicy, PolicyRuntime

        runtime = PolicyRuntime.from_file(spec, scenario=scenario, action_set=action_set_for(scenario.uav.action_set))
        policy = NumpyPolicy(runtime)
    check_policy_fits(policy, scenario, what=spec)
    return policy
