"""``--policy python:package.module:factory``: a policy written (or wrapped) in plain Python.

The factory is imported and called once, before anything is armed: ``factory()`` or, when it
takes a ``scenario`` parameter, ``factory(scenario=scenario)``. It returns an object with

- ``contract``: a :class:`~policy.runtime.contract.PolicyContract` (checked against the scenario);
- ``act(obs, state, *, agent_index, greedy, rng) -> (action, next_state)``, as
  :class:`~policy.runtime.contract.DeployablePolicy` says;
- optionally ``initial_state()`` (default: ``contract.state_dim`` float32 zeros).

Anything that goes wrong while loading (the module does not import, no such factory, the
factory raises, the object lacks ``contract`` or ``act``) is a :class:`PolicyContractError`
naming the spec. At run time :class:`GuardedPythonPolicy` turns an exception in ``act``, a
malformed action or a NaN state into :class:`~policy.runtime.errors.PolicyRuntimeError`, which
the agent's decision step logs as a refusal and answers with a hold.
"""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Mapping
from typing import Any

import numpy as np

from policy.runtime.contract import PolicyContract, PolicyContractError
from policy.runtime.errors import PolicyRuntimeError

PREFIX = "python:"


def parse_python_spec(spec: str) -> tuple[str, str]:
    """``python:package.module:factory`` -> (module, factory); PolicyContractError otherwise."""
    body = spec[len(PREFIX):] if spec.startswith(PREFIX) else spec
    module, sep, factory = body.rpartition(":")
    if not sep or not module or not factory.isidentifier():
        raise PolicyContractError(f"--policy {spec!r}: expected python:package.module:factory")
    return module, factory


def _call_factory(factory: Any, spec: str, scenario: Any) -> Any:
    params: Mapping[str, inspect.Parameter]
    try:
        params = inspect.signature(factory).parameters
    except (TypeError, ValueError):
        params = {}
    try:
        return factory(scenario=scenario) if "scenario" in params else factory()
    except Exception as exc:
        raise PolicyContractError(f"--policy {spec!r}: the factory raised {type(exc).__name__}: {exc}") from None


class GuardedPythonPolicy:
    """The factory's object behind the contract, with every decision checked (module docstring)."""

    def __init__(self, inner: Any, spec: str) -> None:
        self.inner = inner
        self.spec = spec
        self.contract: PolicyContract = inner.contract

    def initial_state(self) -> np.ndarray:
        """(state_dim,) float32: the object's ``initial_state()`` if it has one, else zeros."""
        make = getattr(self.inner, "initial_state", None)
        state = np.zeros(self.contract.state_dim, np.float32) if make is None else np.asarray(make(), np.float32)
        if state.shape != (self.contract.state_dim,):
            raise PolicyContractError(f"--policy {self.spec!r}: initial_state() has shape {state.shape}, "
                                      f"the contract says ({self.contract.state_dim},)")
        return state

    def act(self, obs: np.ndarray, state: np.ndarray, *, agent_index: int, greedy: bool = True,
            rng: np.random.Generator | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The object's decision, checked: PolicyRuntimeError on an exception or a bad result."""
        try:
            result = self.inner.act(obs, state, agent_index=agent_index, greedy=greedy, rng=rng)
            action, new_state = result
        except Exception as exc:
            raise PolicyRuntimeError(f"{self.spec}: act raised {type(exc).__name__}: {exc}") from exc
        return self._checked_action(action), self._checked_state(new_state)

    def _checked_action(self, action: Any) -> np.ndarray:
        arr = np.asarray(action)
        n = self.contract.n_actions
        if n is not None:
            if arr.shape != () or not np.issubdtype(arr.dtype, np.integer) or not 0 <= int(arr) < n:
                raise PolicyRuntimeError(f"{self.spec}: act returned action {action!r}, "
                                         f"expected an integer in [0, {n})")
            return np.int64(arr)
        if arr.shape != (3,) or not np.all(np.isfinite(arr.astype(np.float64))):
            raise PolicyRuntimeError(f"{self.spec}: act returned {action!r}, expected a finite (3,) velocity")
        return arr.astype(np.float32)

    def _checked_state(self, state: Any) -> np.ndarray:
        arr = np.asarray(state, np.float32)
        if arr.shape != (self.contract.state_dim,) or not np.all(np.isfinite(arr)):
            raise PolicyRuntimeError(f"{self.spec}: act returned a state of shape {arr.shape} (or NaN), expected "
                                     f"({self.contract.state_dim},) finite values")
        return arr


def load_python_policy(spec: str, scenario: Any = None) -> GuardedPythonPolicy:
    """Import ``python:package.module:factory``, call the factory, check what it returns."""
    module_name, factory_name = parse_python_spec(spec)
    try:
        module = importlib.import_module(module_name)
    except Exception as exc:  # ImportError, or whatever the module raises while importing
        raise PolicyContractError(f"--policy {spec!r}: cannot import {module_name!r}: "
                                  f"{type(exc).__name__}: {exc}") from None
    factory = getattr(module, factory_name, None)
    if not callable(factory):
        raise PolicyContractError(f"--policy {spec!r}: module {module_name!r} has no callable {factory_name!r}")
    obj = _call_factory(factory, spec, scenario)
    if not isinstance(getattr(obj, "contract", None), PolicyContract):
        raise PolicyContractError(f"--policy {spec!r}: the factory returned {type(obj).__name__}, which has no "
                                  "'contract' (a policy.runtime.contract.PolicyContract)")
    if not callable(getattr(obj, "act", None)):
        raise PolicyContractError(f"--policy {spec!r}: the factory returned {type(obj).__name__}, which has no "
                                  "act(obs, state, *, agent_index, greedy, rng) method")
    policy = GuardedPythonPolicy(obj, spec)
    policy.initial_state()  # a malformed initial state is a load-time error too
    return policy
