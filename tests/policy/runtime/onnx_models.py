"""Small ONNX models built with ``onnx.helper`` (no torch) for the ONNX policy's bad-input tests:
``obs (N, width) @ W -> logits (N, n_out)`` with the contract in metadata_props."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from policy.runtime.contract import PolicyContract

PAPER = PolicyContract(layout_version=3, obs_dim=105, action_set="paper5", n_actions=5, n_agents=None,
                       source="onnx")


def linear_model(path: Path, *, width: int = 105, n_out: int = 5, metadata: dict[str, str] | None = None,
                 weight: np.ndarray | None = None, output_name: str = "logits") -> Path:
    """Write the model; ``metadata`` defaults to :data:`PAPER`'s; ``weight`` (width, n_out)."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    w = np.random.default_rng(0).normal(0, 0.1, (width, n_out)).astype(np.float32) if weight is None else weight
    graph = helper.make_graph(
        [helper.make_node("MatMul", ["obs", "W"], [output_name])], "linear",
        [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["N", width])],
        [helper.make_tensor_value_info(output_name, TensorProto.FLOAT, ["N", n_out])],
        [numpy_helper.from_array(w.astype(np.float32), "W")])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    for key, value in (PAPER.as_metadata() if metadata is None else metadata).items():
        model.metadata_props.add(key=key, value=value)
    onnx.save(model, str(path))
    return path
