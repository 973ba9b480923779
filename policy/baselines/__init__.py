"""Baseline controllers (no torch): ``random``, ``lawnmower``, ``greedy-frontier``, ``bayes-search``
and ``noisy-lawnmower``.

>>> controller = get_baseline("lawnmower", scenario, seed=0)
>>> controller.reset(env); actions = controller.act(env, obs)   # (E, U) for env.step

See :mod:`policy.baselines.base` for the interface and what a baseline may know.
"""

from policy.baselines.base import Controller
from policy.baselines.registry import BASELINE_NAMES, get_baseline

__all__ = ["BASELINE_NAMES", "Controller", "get_baseline"]
