"""Fly a policy on seeded episodes: evaluation figures for the artifact and trajectories for
the plots. Torch-free: ``act`` is any callable obs (E, U, D) -> actions, for example a
memoryless :class:`policy.runtime.numpy_runtime.PolicyRuntime`'s ``act``, or a controller
(:class:`policy.baselines.base.Controller`: ``reset(env)``, ``act(env, obs)``), which is reset
once when the env is and sees the env at every step (a recurrent
:class:`policy.policy_controller.RuntimeController` reads the episode starts from it).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from policy.baselines import Controller
from policy.evaluate import evaluate, summarize
from policy.policy_controller import RuntimeController
from sim.env import SearchEnv
from sim.scenario import Scenario

Act = Callable[[np.ndarray], np.ndarray]


def _stepper(act: Act | Controller, env: SearchEnv) -> Act:
    """obs -> actions for ``env``: ``act`` itself, or a controller reset now and bound to ``env``."""
    if not hasattr(act, "reset"):
        return act
    act.reset(env)
    # hasattr(act, "reset") narrows the union only for reset; act is the Controller here
    return lambda obs: act.act(env, obs)  # type: ignore[union-attr]


def evaluate_policy_file(path: str | Path, scenario: Scenario, episodes: int, seed: int,
                         greedy: bool = True, ablate_avoidance: bool = False) -> dict:
    """Evaluation figures of a policy file on ``episodes`` seeded episodes.

    Normal runs go through :func:`policy.evaluate.evaluate`, the paired episodes every
    baseline is measured on (same ``seed`` -> same worlds). A run trained with
    ``ablate_avoidance`` is measured in the ablated env it was trained in (no reflex), with
    :func:`run_episodes`, since the paired evaluator builds the standard env.
    """
    controller = RuntimeController.from_file(path, scenario, greedy=greedy, seed=seed)
    mode = {"mode": "greedy" if greedy else "sampled", "seed": seed}
    if not ablate_avoidance:
        result = evaluate(scenario, lambda: controller, episodes, seed, policy_name=str(path))
        return {**mode, "evaluator": "policy.evaluate", **result.summary}
    per_episode = run_episodes(scenario, controller, episodes, seed, ablate_avoidance=True)
    return {**mode, "evaluator": "policy.rollout (ablated env)", **summarize(per_episode)}


def run_episodes(scenario: Scenario, act: Act | Controller, episodes: int, seed: int, n_envs: int = 64,
                 ablate_avoidance: bool = False) -> dict[str, np.ndarray]:
    """Per-episode metrics (1-D arrays keyed as the env's ``info["episode"]``) of exactly
    ``episodes`` episodes; each of ``n_envs`` auto-resetting worlds runs a fixed quota, so
    short episodes are not over-counted."""
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    n_envs = min(n_envs, episodes)
    quota = np.full(n_envs, episodes // n_envs)
    quota[: episodes % n_envs] += 1
    env = SearchEnv(scenario, n_envs=n_envs, seed=seed, ablate_avoidance=ablate_avoidance)
    obs = env.reset()
    act = _stepper(act, env)
    done_count = np.zeros(n_envs, np.int64)
    parts: list[dict] = []
    while (done_count < quota).any():
        obs, _, _, _, info = env.step(act(obs))
        if "episode" not in info:
            continue
        ep = info["episode"]
        idx = ep["env_index"]
        keep = done_count[idx] < quota[idx]
        done_count[idx] += 1
        parts.append({k: np.asarray(v)[keep] for k, v in ep.items()})
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


@dataclass
class Trajectory:
    """One recorded episode (world frame, world units). Per step s = 0..S (0 = start):
    uav_pos (S+1, U, 3), uav_active (S+1, U), obstacle_pos (S+1, O, 3), target_pos (S+1, T, 3),
    target_found (S+1, T); obstacle_radius (O,); collided (S+1, U) True on the step a UAV crashed;
    reflex (S+1, U) the avoidance reflex fired; episode: the env's episode metrics."""

    uav_pos: np.ndarray
    uav_active: np.ndarray
    obstacle_pos: np.ndarray
    obstacle_radius: np.ndarray
    target_pos: np.ndarray
    target_found: np.ndarray
    collided: np.ndarray
    reflex: np.ndarray
    episode: dict


def record_episode(scenario: Scenario, act: Act | Controller, seed: int, ablate_avoidance: bool = False) -> Trajectory:
    """Fly one episode in one world and keep every step's positions."""
    env = SearchEnv(scenario, n_envs=1, seed=seed, ablate_avoidance=ablate_avoidance, autoreset=False)
    obs = env.reset()
    act = _stepper(act, env)
    st = env.state
    U = env.n_uav
    frames = {"uav_pos": [st.uav_pos[0].copy()], "uav_active": [st.uav_active[0].copy()],
              "obstacle_pos": [st.obstacle_pos[0].copy()], "target_pos": [st.target_pos[0].copy()],
              "target_found": [st.target_found[0].copy()], "collided": [np.zeros(U, bool)],
              "reflex": [np.zeros(U, bool)]}
    radius = st.obstacle_radius[0].copy()
    for _ in range(scenario.episode.max_steps):
        obs, _, terminated, truncated, info = env.step(act(obs))
        st = env.state
        for key in ("uav_pos", "uav_active", "obstacle_pos", "target_pos", "target_found"):
            frames[key].append(getattr(st, key)[0].copy())
        events = env.last_events
        assert events is not None  # set by every step
        frames["collided"].append(events.collided[0].copy())
        frames["reflex"].append(events.reflex[0].copy())
        if terminated[0] or truncated[0]:
            episode = {k: np.asarray(v)[0].item() for k, v in info["episode"].items()}
            return Trajectory(**{k: np.asarray(v) for k, v in frames.items()}, obstacle_radius=radius,
                              episode=episode)
    raise RuntimeError("episode did not end within max_steps")  # the env truncates at max_steps
