"""The paper's stopping rule: stop when the expected return has settled.

The paper trains "until convergence" and plots the average return per 100 episodes
(Figure 5a). We read convergence as: the variance of the last ``window`` block averages
(each block the mean return of ``block_episodes`` consecutive episodes, the paper's estimate
of E[J]) falls below ``threshold``. The rule only fires once ``window`` full blocks exist.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np


@dataclass
class VarianceStoppingRule:
    """Feed episode returns with :meth:`update`; it returns True once converged.

    block_episodes: episodes per block average (100, as in Figure 5).
    window: how many recent block averages the variance is taken over.
    threshold: variance (return units squared) below which training stops.
    """

    block_episodes: int = 100
    window: int = 10
    threshold: float = 1.0
    _pending: list[float] = field(default_factory=list)
    _blocks: deque = field(default_factory=deque)
    converged: bool = False

    def __post_init__(self) -> None:
        if self.block_episodes < 1 or self.window < 2:
            raise ValueError(f"stopping rule needs block_episodes >= 1 and window >= 2, got "
                             f"{self.block_episodes}, {self.window}")
        if self.threshold < 0:
            raise ValueError(f"stopping threshold must be >= 0, got {self.threshold}")
        self._blocks = deque(self._blocks, maxlen=self.window)

    def update(self, episode_returns: np.ndarray | list[float]) -> bool:
        """Add returns of finished episodes (in order); True when the rule has fired."""
        for value in np.asarray(episode_returns, dtype=np.float64).ravel():
            self._pending.append(float(value))
            if len(self._pending) == self.block_episodes:
                self._blocks.append(float(np.mean(self._pending)))
                self._pending.clear()
                if len(self._blocks) == self.window and self.variance() < self.threshold:
                    self.converged = True
        return self.converged

    def variance(self) -> float:
        """Population variance of the block averages held now (inf with fewer than 2)."""
        if len(self._blocks) < 2:
            return float("inf")
        return float(np.var(np.asarray(self._blocks)))

    def state_dict(self) -> dict:
        return {"pending": list(self._pending), "blocks": list(self._blocks), "converged": self.converged}

    def load_state_dict(self, state: dict) -> None:
        self._pending = [float(v) for v in state["pending"]]
        self._blocks = deque((float(v) for v in state["blocks"]), maxlen=self.window)
        self.converged = bool(state["converged"])
