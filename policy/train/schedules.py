"""Exploration-rate schedules for the paper's epsilon-greedy action choice (section 2).

The paper starts at epsilon = 0.5 (Table 1) and says epsilon "decays with time steps" without
giving the law; we offer exponential (the default) and linear decay per episode, floored at
``end``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

SCHEDULE_KINDS = ("exponential", "linear", "constant")


@dataclass(frozen=True)
class EpsilonSchedule:
    """epsilon(episode) for episode = 0, 1, 2, ...

    exponential: end + (start - end) * exp(-episode / decay_episodes)
    linear: start -> end over decay_episodes, then end
    constant: start
    """

    start: float = 0.5
    end: float = 0.01
    decay_episodes: float = 20_000.0
    kind: str = "exponential"

    def __post_init__(self) -> None:
        if self.kind not in SCHEDULE_KINDS:
            raise ValueError(f"epsilon schedule kind must be one of {SCHEDULE_KINDS}, got {self.kind!r}")
        if not (0.0 <= self.end <= 1.0 and 0.0 <= self.start <= 1.0):
            raise ValueError(f"epsilon start and end must lie in [0, 1], got {self.start}, {self.end}")
        if self.decay_episodes <= 0:
            raise ValueError(f"epsilon decay_episodes must be > 0, got {self.decay_episodes}")

    def value(self, episode: float) -> float:
        """Epsilon after ``episode`` completed episodes."""
        if episode < 0:
            raise ValueError(f"episode must be >= 0, got {episode}")
        if self.kind == "constant":
            return self.start
        if self.kind == "linear":
            frac = min(1.0, episode / self.decay_episodes)
            return self.start + (self.end - self.start) * frac
        return self.end + (self.start - self.end) * math.exp(-episode / self.decay_episodes)
