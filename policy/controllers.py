"""Policy resolution for evaluation: a baseline name, a shipped trained policy or a policy file
becomes a controller factory (:func:`resolve_controller`, the one place to extend).

Trained policies act through :class:`policy.policy_controller.RuntimeController` (the numpy
:class:`policy.runtime.numpy_runtime.PolicyRuntime`, no torch), checked against the scenario when loaded.
Exported ONNX models and ``python:package.module:factory`` policies are loaded by
:func:`policy.runtime.loading.load_deployable_policy` (the agent's own loader) and act through
:class:`policy.deployable_controller.DeployableController`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path

from policy.baselines import BASELINE_NAMES, Controller, get_baseline
from policy.policy_controller import RuntimeController
from sim.scenario import Scenario

MODES = ("greedy", "sampled")


def _shipped_policy_names() -> list[str]:
    from policy.runtime.artifact import shipped_policy_names

    return shipped_policy_names()


def _check_known_npz(name_or_path: str) -> None:
    """Raise ValueError naming every kind of policy when ``name_or_path`` is neither a ``.npz``
    file nor a shipped policy name."""
    shipped = _shipped_policy_names()
    path = Path(name_or_path)
    if not (path.suffix == ".npz" or path.exists() or name_or_path in shipped):
        raise ValueError(f"unknown policy '{name_or_path}': baselines are {list(BASELINE_NAMES)}, shipped "
                         f"policies are {shipped}, or give a .npz policy file, an .onnx model or "
                         "python:package.module:factory")


def resolve_controller(name_or_path: str, scenario: Scenario, seed: int = 0,
                       mode: str = "greedy", contract_fields: Mapping[str, str] | None = None
                       ) -> Callable[[], Controller]:
    """A zero-argument factory of fresh controllers for ``name_or_path``.

    Baseline names (:data:`~policy.baselines.BASELINE_NAMES`) come first; then ``*.onnx`` models
    and ``python:...`` policies (checked against the scenario, as the agent checks them); otherwise
    a shipped policy name or a path to a ``.npz`` policy file, loaded once here (so a bad file fails before
    any episode runs) and checked against ``scenario``. ``mode``: greedy (most probable action),
    sampled (seeded), or recommended (:func:`resolve_deployment`). ``contract_fields``: the
    contract of an ``.onnx`` model without this project's metadata (``--policy-meta``; refused
    for any other kind). Raises ValueError naming the baselines and shipped policies for an
    unknown name.
    """
    return resolve_deployment(name_or_path, scenario, seed, mode, contract_fields)[1]


def resolve_deployment(name_or_path: str, scenario: Scenario, seed: int = 0, mode: str = "recommended",
                       contract_fields: Mapping[str, str] | None = None
                       ) -> tuple[str, Callable[[], Controller]]:
    """(the mode it flies in, a factory of fresh controllers) for ``name_or_path``, the policy
    loaded and checked once (:func:`resolve_controller` for the kinds). The mode is ``mode``
    itself when it is greedy or sampled; for ``recommended``, the ``recommended_mode`` its
    artifact or model records (the trainer's own greedy-vs-sampled evaluation), ``greedy`` for a
    baseline."""
    if mode != "recommended" and mode not in MODES:
        raise ValueError(f"mode must be recommended or one of {list(MODES)}, got '{mode}'")
    if name_or_path in BASELINE_NAMES:
        if contract_fields:
            raise ValueError(f"--policy-meta applies to .onnx models only, not to the baseline {name_or_path!r}")
        return ("greedy" if mode == "recommended" else mode), lambda: get_baseline(name_or_path, scenario, seed)
    from policy.runtime.loading import load_deployable_policy, policy_kind

    if policy_kind(name_or_path) != "npz" or contract_fields:
        from policy.deployable_controller import DeployableController

        deployable = load_deployable_policy(name_or_path, scenario, contract_fields)
        chosen = deployable.contract.recommended_mode if mode == "recommended" else mode
        return chosen, lambda: DeployableController(deployable, greedy=chosen == "greedy", seed=seed)
    _check_known_npz(name_or_path)
    loaded = RuntimeController.from_file(name_or_path, scenario, seed=seed)
    chosen = loaded.runtime.contract.recommended_mode if mode == "recommended" else mode
    return chosen, lambda: RuntimeController(loaded.runtime, greedy=chosen == "greedy", seed=seed)
