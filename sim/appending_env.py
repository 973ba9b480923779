"""A batched env whose observations carry extra values after its own (the base of
:class:`sim.peer_pool.PeerPooledEnv` and :class:`policy.advice.AdvisedEnv`)."""

from __future__ import annotations

from typing import Any

import numpy as np

from sim.observation import ObservationLayout


class AppendingEnv:
    """Wraps a batched env (a :class:`sim.env.SearchEnv` or another wrapper): ``reset`` and
    ``step`` return its observations (E, U, D) with :meth:`extend`'s values after them, and
    ``layout`` / ``obs_dim`` describe the longer vector. Everything else is the wrapped env's
    (``state``, ``scenario``, ``action_set``, ...), so trainers and baselines read the wrapper
    as they read the env. It pickles with whatever the subclass keeps (checkpoints resume)."""

    def __init__(self, env: Any, layout: ObservationLayout) -> None:
        self.env = env
        self.layout = layout
        self.obs_dim = layout.dim

    def __getattr__(self, name: str) -> Any:
        if name == "env":  # not set yet (unpickling): no recursion
            raise AttributeError(name)
        return getattr(self.env, name)

    def after_reset(self) -> None:
        """Called after the wrapped env's reset, before :meth:`extend` (nothing by default)."""

    def extend(self, obs: np.ndarray) -> np.ndarray:
        """obs (E, U, D) of the wrapped env's current state -> (E, U, layout.dim)."""
        raise NotImplementedError

    def reset(self) -> np.ndarray:
        obs = self.env.reset()
        self.after_reset()
        return self.extend(obs)

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, Any, Any, Any, dict]:
        obs, reward, terminated, truncated, info = self.env.step(actions)
        return self.extend(obs), reward, terminated, truncated, info
