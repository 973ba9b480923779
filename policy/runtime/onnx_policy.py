"""An exported ONNX model flown with ONNX Runtime on CPU (the ``onnx`` extra; never torch).

The model's interface (what ``swarmsearch export --format onnx`` writes and what a model
exported from any other trainer must offer)::

    inputs   obs          float32 (N, obs_dim)     raw observations (sim.observation), not normalised
             agent_index  int64   (N,)             optional: the UAV index, for per-agent networks
             state_in     float32 (N, state_dim)   only when state_dim > 0
    outputs  logits       float32 (N, n_actions)   unnormalised log-probabilities (discrete), or
                                  (N, 3)           the mean velocity, world units per step (continuous)
             state_out    float32 (N, state_dim)   only when state_dim > 0
             log_std      float32 (N, 3)           optional, continuous only: for sampled actions

and the :class:`~policy.runtime.contract.PolicyContract` in the model's ``metadata_props``
(``swarmsearch.obs_dim``, ...: :meth:`PolicyContract.as_metadata`), or given from outside for a
model exported elsewhere (``contract_fields``: the command line's ``--policy-meta``, which
takes the place of the model's own keys where both have one). The batch dimension N may
be symbolic or 1. The session runs with one intra-op and one inter-op thread: agents are many
small processes on few cores. Actions are chosen here from ``logits`` exactly as the numpy
runtime chooses them (argmax, or the inverse CDF of the softmax at one uniform draw).
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from policy.runtime.contract import PolicyContract, PolicyContractError
from policy.runtime.errors import PolicyRuntimeError

log = logging.getLogger(__name__)

INPUT_OBS, INPUT_AGENT, INPUT_STATE = "obs", "agent_index", "state_in"
OUTPUT_LOGITS, OUTPUT_STATE, OUTPUT_LOG_STD = "logits", "state_out", "log_std"
_FLOAT, _INT64 = "tensor(float)", "tensor(int64)"


def _import_onnxruntime() -> Any:
    try:
        import onnxruntime
    except ImportError:
        raise PolicyContractError("ONNX policies need onnxruntime: pip install 'swarmsearch[onnx]'") from None
    return onnxruntime


def _session_options(ort: Any) -> Any:
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    opts.inter_op_num_threads = 1
    opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    opts.log_severity_level = 3  # errors only: a refused model is reported by us, in one line
    return opts


def _check_arg(what: str, kind: str, arg: Any, dtype: str, width: int) -> None:
    """One input or output: its element type and shape (batch, width); symbolic dims pass."""
    if arg.type != dtype:
        raise PolicyContractError(f"{what}: {kind} '{arg.name}' is {arg.type}, expected {dtype}")
    shape = list(arg.shape)
    if width == 0:  # (N,) agent index
        if len(shape) != 1:
            raise PolicyContractError(f"{what}: {kind} '{arg.name}' has shape {shape}, expected [N]")
        return
    if len(shape) != 2:
        raise PolicyContractError(f"{what}: {kind} '{arg.name}' has shape {shape}, expected [N, {width}]")
    if isinstance(shape[1], int) and shape[1] != width:
        raise PolicyContractError(f"{what}: {kind} '{arg.name}' has {shape[1]} values per row, "
                                  f"the contract says {width}")
    if isinstance(shape[0], int) and shape[0] != 1:
        raise PolicyContractError(f"{what}: {kind} '{arg.name}' has a fixed batch of {shape[0]}, expected N or 1")


def check_session_io(session: Any, contract: PolicyContract, what: str) -> None:
    """Raise :class:`PolicyContractError` naming the first input or output that breaks the
    interface of the module docstring for ``contract``."""
    inputs = {arg.name: arg for arg in session.get_inputs()}
    outputs = {arg.name: arg for arg in session.get_outputs()}
    out_width = contract.n_actions if contract.n_actions is not None else 3
    wanted_in = {INPUT_OBS: (_FLOAT, contract.obs_dim)}
    wanted_out = {OUTPUT_LOGITS: (_FLOAT, out_width)}
    if contract.state_dim > 0:
        wanted_in[INPUT_STATE] = (_FLOAT, contract.state_dim)
        wanted_out[OUTPUT_STATE] = (_FLOAT, contract.state_dim)
    allowed_in = {*wanted_in, INPUT_AGENT}
    allowed_out = {*wanted_out, *(() if contract.n_actions is not None else (OUTPUT_LOG_STD,))}
    for kind, have, wanted, allowed in (("input", inputs, wanted_in, allowed_in),
                                        ("output", outputs, wanted_out, allowed_out)):
        for name in wanted:
            if name not in have:
                raise PolicyContractError(f"{what}: the model has no {kind} '{name}' (it has {sorted(have)})")
        extra = sorted(set(have) - allowed)
        if extra and kind == "input":
            raise PolicyContractError(f"{what}: unexpected model input(s) {extra} (allowed: {sorted(allowed)})")
    for name, (dtype, width) in wanted_in.items():
        _check_arg(what, "input", inputs[name], dtype, width)
    for name, (dtype, width) in wanted_out.items():
        _check_arg(what, "output", outputs[name], dtype, width)
    if INPUT_AGENT in inputs:
        _check_arg(what, "input", inputs[INPUT_AGENT], _INT64, 0)
    if OUTPUT_LOG_STD in outputs and contract.n_actions is None:
        _check_arg(what, "output", outputs[OUTPUT_LOG_STD], _FLOAT, 3)


def choose_action(out: np.ndarray, discrete: bool, greedy: bool, rng: np.random.Generator | None,
                  log_std: np.ndarray | None = None) -> np.ndarray:
    """One UAV's network output (out,) -> an int64 index (discrete: argmax, or the softmax's
    inverse CDF at one ``rng.random()``, as :class:`~policy.runtime.numpy_runtime.PolicyRuntime`
    draws) or a (3,) float32 velocity (the mean, or mean + exp(log_std) * normal)."""
    if not greedy and rng is None:
        raise ValueError("sampled actions need a numpy Generator (rng)")
    out = out.astype(np.float64)
    if discrete:
        z = np.exp(out - out.max())
        probs = z / z.sum()
        if greedy:
            return np.int64(probs.argmax())
        assert rng is not None  # refused above for sampled actions
        u = rng.random((1,))
        return np.int64(min(int((np.cumsum(probs) < u).sum()), probs.size - 1))
    if greedy or log_std is None:
        return out.astype(np.float32)
    assert rng is not None  # refused above for sampled actions
    return (out + np.exp(log_std) * rng.standard_normal(out.shape)).astype(np.float32)


class OnnxPolicy:
    """A :class:`~policy.runtime.contract.DeployablePolicy` over an ONNX Runtime session.

    Raises :class:`PolicyContractError` (one line naming what differs) for a file that is not
    ONNX, a missing or malformed metadata key, or inputs/outputs that do not match the
    contract; :meth:`act` raises :class:`PolicyRuntimeError` on NaN or infinite outputs.
    ``contract_fields``: contract metadata from outside the model
    (:func:`~policy.runtime.contract.parse_contract_fields`), over the model's own.
    """

    def __init__(self, path: str | Path, contract_fields: Mapping[str, str] | None = None) -> None:
        ort = _import_onnxruntime()
        self.path = Path(path)
        what = str(self.path)
        data = self.path.read_bytes()
        try:
            self.session = ort.InferenceSession(data, _session_options(ort), providers=["CPUExecutionProvider"])
        except Exception as exc:  # onnxruntime raises its own classes (InvalidProtobuf, Fail, ...)
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise PolicyContractError(f"{what}: not a loadable ONNX model ({first[:200]})") from None
        props = dict(self.session.get_modelmeta().custom_metadata_map)
        for key, value in (contract_fields or {}).items():
            if key in props and props[key] != value:
                log.warning("%s: --policy-meta %s=%s replaces the model's own %r", what,
                            key.removeprefix("swarmsearch."), value, props[key])
        self.contract = PolicyContract.from_metadata({**props, **(contract_fields or {})}, what=what)
        check_session_io(self.session, self.contract, what)
        names = {arg.name for arg in self.session.get_inputs()}
        self._takes_agent = INPUT_AGENT in names
        out_names = [arg.name for arg in self.session.get_outputs()]
        self._outputs = [OUTPUT_LOGITS] + [n for n in (OUTPUT_STATE, OUTPUT_LOG_STD) if n in out_names]
        self._discrete = self.contract.n_actions is not None

    def initial_state(self) -> np.ndarray:
        """(state_dim,) float32 zeros."""
        return np.zeros(self.contract.state_dim, np.float32)

    def act(self, obs: np.ndarray, state: np.ndarray, *, agent_index: int, greedy: bool = True,
            rng: np.random.Generator | None = None) -> tuple[np.ndarray, np.ndarray]:
        """obs (obs_dim,), state (state_dim,) -> (action, next state (state_dim,) float32)."""
        feed = {INPUT_OBS: np.asarray(obs, np.float32).reshape(1, self.contract.obs_dim)}
        if self._takes_agent:
            feed[INPUT_AGENT] = np.array([int(agent_index)], np.int64)
        if self.contract.state_dim > 0:
            feed[INPUT_STATE] = np.asarray(state, np.float32).reshape(1, self.contract.state_dim)
        results = dict(zip(self._outputs, self.session.run(self._outputs, feed), strict=True))
        out = np.asarray(results[OUTPUT_LOGITS])[0]
        new_state = (np.asarray(results[OUTPUT_STATE], np.float32)[0] if self.contract.state_dim > 0
                     else np.zeros(0, np.float32))
        if not (np.all(np.isfinite(out)) and np.all(np.isfinite(new_state))):
            raise PolicyRuntimeError(f"{self.path}: the model returned NaN or infinite values")
        log_std = np.asarray(results[OUTPUT_LOG_STD])[0] if OUTPUT_LOG_STD in results else None
        return choose_action(out, self._discrete, greedy, rng, log_std), new_state


def write_contract_metadata(path: str | Path, contract: PolicyContract) -> Path:
    """Put ``contract`` into the ONNX model at ``path`` (its ``metadata_props``, replacing any
    ``swarmsearch.*`` entries) and check the model; needs the ``onnx`` package."""
    import onnx

    model = onnx.load(str(path))
    kept = [(p.key, p.value) for p in model.metadata_props if not p.key.startswith("swarmsearch.")]
    del model.metadata_props[:]
    for key, value in [*kept, *contract.as_metadata().items()]:
        model.metadata_props.add(key=key, value=value)
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return Path(path)
