"""When a training run stops: the :class:`Budget` the loop checks after every iteration.

Torch-free, so the command line and :mod:`policy.train.config` can build one without
importing the trainers.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class Budget:
    """When to stop: whichever limit comes first (None = no limit). ``stop_at_success``
    stops once the last 1000 training episodes reached that success rate with no collision;
    ``use_stopping_rule`` honours a trainer's own rule (the paper's variance rule)."""

    max_iterations: int | None = None
    max_episodes: int | None = None
    max_uav_steps: int | None = None
    max_seconds: float | None = None
    stop_at_success: float | None = None
    use_stopping_rule: bool = True
