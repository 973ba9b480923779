"""``swarmsearch export``: a trained ``.npz`` policy as an ONNX model any runtime can fly."""

from __future__ import annotations

import argparse
import logging

HELP = "export a trained policy (.npz or a shipped name) to ONNX, with its contract in the metadata"
DESCRIPTION = """Export a policy artifact to ONNX with torch's exporter (the train extra). The model takes
raw observations (`obs`, float32 (N, obs_dim); `agent_index`, int64 (N,) for per-agent or
agent-indexed networks; `state_in` for recurrent ones) and returns `logits` (and `state_out`,
`log_std`); the policy contract (observation layout and size, action set, team size, state
size, recommended mode) is in the model's metadata_props under swarmsearch.*. The exported
model is checked against the numpy runtime on random observations before the command ends.
Fly it with `swarmsearch agent|swarm|eval --policy model.onnx` (the onnx extra: onnxruntime).

examples:
  swarmsearch export --policy paper --format onnx --out paper.onnx
  swarmsearch export --policy runs/paper/policy.npz --format onnx --out runs/paper/policy.onnx"""

log = logging.getLogger(__name__)
#: Largest allowed difference between the exported model's outputs and the numpy runtime's.
TOLERANCE = 1e-5


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--policy", required=True, help="a shipped policy name or a .npz artifact path")
    parser.add_argument("--format", choices=("onnx",), default="onnx", help="output format (default onnx)")
    parser.add_argument("--out", required=True, help="the model file to write (e.g. model.onnx)")
    parser.add_argument("--opset", type=int, default=17, help="ONNX opset version (default 17)")
    parser.add_argument("--check-samples", type=int, default=256,
                        help="random observations the exported model is compared on (default 256; 0 skips)")


def run(args: argparse.Namespace) -> int:
    from policy.runtime.numpy_runtime import PolicyRuntime
    from policy.runtime.onnx_policy import OnnxPolicy
    from policy.train.onnx_export import export_onnx, max_export_error

    runtime = PolicyRuntime.from_file(args.policy, layout_version=None)
    path = export_onnx(runtime, args.out, opset=args.opset)
    if args.check_samples > 0:
        error = max_export_error(runtime, OnnxPolicy(path), n_samples=args.check_samples, seed=0)
        if not error <= TOLERANCE:
            raise ValueError(f"{path}: the exported model differs from the numpy runtime by {error:.2e} "
                             f"(more than {TOLERANCE:.0e})")
        log.info("exported model matches the numpy runtime within %.2e", error)
    print(f"wrote {path}")  # noqa: T201
    return 0
