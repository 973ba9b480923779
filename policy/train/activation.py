"""Activations of the training networks, as fast as torch's CPU kernels allow.

``torch.tanh`` on float32 CPU tensors is about three times slower than ``torch.sigmoid``
(measured on this project's 2-core AMD EPYC, torch 2.x, one thread: 0.82 ms against 0.35 ms
for 4096 x 64 values), and the tanh layers were a fifth of the PPO update's time.
:func:`tanh` computes ``2 sigmoid(2x) - 1`` (the same function; within 2e-7 of ``torch.tanh``
in float32) and back-propagates with ``aten.tanh_backward`` from the output, as torch's own
tanh does. The numpy runtime keeps ``np.tanh``; the two agree far inside its 1e-5 contract.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import torch

__all__ = ["activation_fn", "tanh"]


class _SigmoidTanh(torch.autograd.Function):
    """tanh(x) = 2 sigmoid(2x) - 1, gradient (1 - y^2) from the saved output y."""

    @staticmethod
    def forward(ctx: Any, x: torch.Tensor) -> torch.Tensor:
        y = torch.sigmoid(x * 2.0).mul_(2.0).sub_(1.0)
        ctx.save_for_backward(y)
        return y

    @staticmethod
    def backward(ctx: Any, grad: torch.Tensor) -> torch.Tensor:
        (y,) = ctx.saved_tensors
        return torch.ops.aten.tanh_backward(grad, y)


def tanh(x: torch.Tensor) -> torch.Tensor:
    """Elementwise tanh of any tensor (float32 or float64), differentiable."""
    return _SigmoidTanh.apply(x)


def activation_fn(name: str) -> Callable[[torch.Tensor], torch.Tensor]:
    """The hidden-layer activation of a :class:`~policy.runtime.spec.NetworkSpec`: ``"tanh"``
    (:func:`tanh`) or ``"relu"``."""
    if name == "tanh":
        return tanh
    if name == "relu":
        return torch.relu
    raise ValueError(f"activation must be 'tanh' or 'relu', got {name!r}")
