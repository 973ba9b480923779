"""Advice: a scripted searcher's proposed action as an input of a learned policy.

A policy trained with an advisor (``swarmsearch train --advisor lawnmower``) reads, after the
observation that :mod:`sim.observation` builds, the action the advisor would take for the same
UAV at the same step (the part ``advice`` of the advised layout, :func:`advised_layout`):

- a discrete action set: the advisor's action as a one-hot over the set (``n`` values);
- the continuous set: the advisor's displacement divided by the speed (3 values, in [-1, 1]).

The policy learns when to follow the planner and when to leave it: residual learning over a
planner, as in "Residual Policy Learning" (Silver et al., 2018) and "Residual Reinforcement
Learning for Robot Control" (Johannink et al., ICRA 2019), here with the planner's action as an
input rather than a summand, since the actions are discrete. Why here: the lawnmower's action
depends on how far its plan has got, which no observation shows, so a memoryless policy cannot
imitate it (DAgger failed, README) and PPO from scratch has to discover sweeping first; with the
advice in its input, following the sweep is one linear read-out, and PPO's updates go to what the
sweep does not do (chasing a target that fled, searching again where a peer was lost).

The advisor runs beside the policy everywhere the policy flies, fed what the policy may know:

- training and ``swarmsearch eval``: the batched baseline (:func:`policy.baselines.get_baseline`)
  over the same env, stepped once per decision (:class:`Advice`, :class:`AdvisedEnv`);
- the deployed agent: the same baseline flown by that one UAV from its own sensing and the team
  messages it heard (:mod:`sitl_bridge.agent.advised_policy`).

The advisor's name is part of the policy's contract (``advisor``): the artifact header stores it,
and an ONNX model declares it in ``swarmsearch.advisor``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sim.appending_env import AppendingEnv
from sim.observation import ObservationLayout
from sim.peer_pool import with_peer_pool

#: The baselines a policy may be advised by: deterministic, and flown by the deployed agent too
#: (:data:`sitl_bridge.agent.config.AGENT_BASELINES`).
ADVISORS = ("lawnmower", "greedy-frontier", "bayes-search", "herding-sweep", "drift-sweep", "pooled-sweep")
#: The name of the advice part of an advised observation layout.
ADVICE_PART = "advice"


def check_advisor(name: str | None) -> None:
    """ValueError naming the advisors when ``name`` is not one (None: no advisor, fine)."""
    if name is not None and name not in ADVISORS:
        raise ValueError(f"unknown advisor {name!r}: choose one of {', '.join(ADVISORS)}")


def advice_size(n_actions: int | None) -> int:
    """Values the advice adds to an observation: ``n_actions`` (one-hot), or 3 (continuous)."""
    return 3 if n_actions is None else int(n_actions)


def advice_features(actions: np.ndarray, n_actions: int | None, speed: float) -> np.ndarray:
    """The advice part (..., :func:`advice_size`) float32 of the advisor's ``actions``: (...) int
    indices of a discrete set, or (..., 3) world units per step for the continuous set."""
    actions = np.asarray(actions)
    if n_actions is None:
        return (actions.astype(np.float64) / float(speed)).astype(np.float32)
    index = actions.astype(np.int64)
    if np.any(index < 0) or np.any(index >= n_actions):
        raise ValueError(f"advisor action outside 0..{n_actions - 1}: {np.unique(index).tolist()}")
    return np.eye(n_actions, dtype=np.float32)[index]


def advised(obs: np.ndarray, actions: np.ndarray, n_actions: int | None, speed: float) -> np.ndarray:
    """``obs`` (..., D) with the advice of ``actions`` appended: (..., D + advice_size) float32."""
    features = advice_features(actions, n_actions, speed)
    return np.concatenate([np.asarray(obs, np.float32), features], axis=-1)


def advised_layout(layout: ObservationLayout, n_actions: int | None) -> ObservationLayout:
    """``layout`` followed by the advice part (same version: the observation itself is unchanged)."""
    return ObservationLayout(version=layout.version, names=(*layout.names, ADVICE_PART),
                             sizes=(*layout.sizes, advice_size(n_actions)))


class Advice:
    """The batched advisor beside a policy in a :class:`sim.env.SearchEnv`: ``reset(env)`` after
    the env's reset, then ``augment(env, obs)`` once per step, before the policy acts (the
    advisor is stateful: its plan advances with each call). Deterministic."""

    def __init__(self, name: str, scenario: Any, seed: int = 0) -> None:
        from policy.baselines import get_baseline

        check_advisor(name)
        self.name = name
        self.controller = get_baseline(name, scenario, seed)
        #: the advisor's actions (E, U) (or (E, U, 3)) of the last :meth:`augment`
        self.last_actions: np.ndarray | None = None

    def reset(self, env: Any) -> None:
        self.controller.reset(env)

    def augment(self, env: Any, obs: np.ndarray) -> np.ndarray:
        """obs (E, U, D) -> (E, U, D + advice_size): the advisor's actions for this step appended."""
        actions = np.asarray(self.controller.act(env, obs))
        self.last_actions = actions
        return advised(obs, actions, env.action_set.n, env.scenario.uav.speed)


def flown_observation(env: Any, obs: np.ndarray, peer_pool: bool, advice: Advice | None) -> np.ndarray:
    """obs (E, U, D) of a batched env as a policy reads it: the pooled peers
    (:mod:`sim.peer_pool`) appended when ``peer_pool``, then the advice when ``advice`` is given
    (stepping the advisor), the order :class:`policy.train.base.BatchedTrainer` trains in."""
    if peer_pool:
        obs = with_peer_pool(env, obs)
    return obs if advice is None else advice.augment(env, obs)


def advice_for(advisor: str | None, env: Any, seed: int = 0) -> Advice | None:
    """The advisor ``advisor`` (a policy contract's; None: no advice, None returned) reset on
    ``env``, for a controller that flies an advised policy there."""
    if advisor is None:
        return None
    advice = Advice(advisor, env.scenario, seed)
    advice.reset(env)
    return advice


class AdvisedEnv(AppendingEnv):
    """A batched env whose observations carry an advisor's actions (module docstring), after
    the env's own (:class:`sim.appending_env.AppendingEnv`: trainers and baselines read it as
    a :class:`sim.env.SearchEnv`). It pickles with the advisor's plan (checkpoints resume
    exactly)."""

    def __init__(self, env: Any, advisor: str, seed: int = 0) -> None:
        self.advice = Advice(advisor, env.scenario, seed)
        super().__init__(env, advised_layout(env.layout, env.action_set.n))

    def after_reset(self) -> None:
        self.advice.reset(self.env)

    def extend(self, obs: np.ndarray) -> np.ndarray:
        return self.advice.augment(self.env, obs)
