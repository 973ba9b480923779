"""Accumulate the env's finished-episode metrics into per-iteration figures and the paper's
100-episode blocks (Figure 5a/5b)."""

from __future__ import annotations

import numpy as np

EPISODE_KEYS = ("return", "targets_found", "success", "collisions", "steps")


def concat_episodes(parts: list[dict]) -> dict[str, np.ndarray]:
    """Join several ``info["episode"]`` dicts (1-D arrays) into one, keeping EPISODE_KEYS."""
    if not parts:
        return {k: np.zeros(0) for k in EPISODE_KEYS}
    return {k: np.concatenate([np.asarray(p[k], dtype=np.float64) for p in parts]) for k in EPISODE_KEYS}


def summarize(episodes: dict[str, np.ndarray]) -> dict[str, float]:
    """Mean return, targets found, success rate, collisions per episode, steps (NaN when empty)."""
    n = len(episodes["return"])
    if n == 0:
        nan = float("nan")
        return {"mean_return": nan, "targets_found": nan, "success_rate": nan,
                "collisions_per_episode": nan, "mean_steps": nan}
    return {
        "mean_return": float(np.mean(episodes["return"])),
        "targets_found": float(np.mean(episodes["targets_found"])),
        "success_rate": float(np.mean(episodes["success"])),
        "collisions_per_episode": float(np.mean(episodes["collisions"])),
        "mean_steps": float(np.mean(episodes["steps"])),
    }


class BlockAverager:
    """Cuts the stream of finished episodes into blocks of ``block_episodes`` and averages each."""

    def __init__(self, block_episodes: int = 100) -> None:
        self.block_episodes = block_episodes
        self._pending: dict[str, list[float]] = {k: [] for k in EPISODE_KEYS}
        self.blocks_done = 0

    def add(self, episodes: dict[str, np.ndarray]) -> list[dict]:
        """Fold episodes in; returns the rows of the blocks this completed."""
        rows = []
        for i in range(len(episodes["return"])):
            for k in EPISODE_KEYS:
                self._pending[k].append(float(episodes[k][i]))
            if len(self._pending["return"]) == self.block_episodes:
                block = {k: np.asarray(v) for k, v in self._pending.items()}
                self.blocks_done += 1
                rows.append({"block": self.blocks_done, "episodes": self.blocks_done * self.block_episodes,
                             **summarize(block)})
                self._pending = {k: [] for k in EPISODE_KEYS}
        return rows

    def state_dict(self) -> dict:
        return {"pending": {k: list(v) for k, v in self._pending.items()}, "blocks_done": self.blocks_done,
                "block_episodes": self.block_episodes}

    def load_state_dict(self, state: dict) -> None:
        self._pending = {k: [float(x) for x in state["pending"][k]] for k in EPISODE_KEYS}
        self.blocks_done = int(state["blocks_done"])
        self.block_episodes = int(state["block_episodes"])
