"""Fly a policy on seeded episodes: evaluation figures for the artifact and trajectories for
the plots. Torch-free: ``act`` is any callable obs (E, U, D) -> actions, for example a
:class:`policy.runtime.PolicyRuntime`.

Evaluation is unbiased under auto-reset: ``n_envs`` worlds each run a fixed quota of
episodes (``episodes`` split evenly), so short episodes are not over-counted.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from policy.episode_stats import EPISODE_KEYS
from sim.env import SearchEnv
from sim.scenario import Scenario

Act = Callable[[np.ndarray], np.ndarray]
EVAL_KEYS = (*EPISODE_KEYS, "steps_to_find_all", "coverage", "border_crossings", "path_length")


def run_episodes(scenario: Scenario, act: Act, episodes: int, seed: int, n_envs: int = 100,
                 ablate_avoidance: bool = False) -> dict[str, np.ndarray]:
    """Metrics of exactly ``episodes`` episodes, as 1-D arrays (keys EVAL_KEYS)."""
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    n_envs = min(n_envs, episodes)
    quota = np.full(n_envs, episodes // n_envs)
    quota[: episodes % n_envs] += 1
    env = SearchEnv(scenario, n_envs=n_envs, seed=seed, ablate_avoidance=ablate_avoidance)
    obs = env.reset()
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
        parts.append({k: np.asarray(ep[k])[keep] for k in EVAL_KEYS})
    return {k: np.concatenate([p[k] for p in parts]).astype(np.float64) for k in EVAL_KEYS}


def evaluation_figures(metrics: dict[str, np.ndarray]) -> dict[str, float]:
    """Success rate with a Wilson 95% interval, steps to find all (mean, p95 over successes),
    collisions per episode, the fraction of episodes with any collision, coverage, targets."""
    n = len(metrics["success"])
    wins = float(np.sum(metrics["success"]))
    low, high = wilson_interval(wins, n)
    found_all = metrics["steps_to_find_all"][np.isfinite(metrics["steps_to_find_all"])]
    return {
        "episodes": n,
        "success_rate": wins / n,
        "success_ci95": [low, high],
        "mean_steps_to_find_all": float(found_all.mean()) if found_all.size else float("nan"),
        "p95_steps_to_find_all": float(np.percentile(found_all, 95)) if found_all.size else float("nan"),
        "collisions_per_episode": float(metrics["collisions"].mean()),
        "episodes_with_collision": float(np.mean(metrics["collisions"] > 0)),
        "targets_found": float(metrics["targets_found"].mean()),
        "coverage": float(metrics["coverage"].mean()),
        "mean_return": float(metrics["return"].mean()),
    }


def wilson_interval(successes: float, n: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (float(max(0.0, centre - half)), float(min(1.0, centre + half)))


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


def record_episode(scenario: Scenario, act: Act, seed: int, ablate_avoidance: bool = False) -> Trajectory:
    """Fly one episode in one world and keep every step's positions."""
    env = SearchEnv(scenario, n_envs=1, seed=seed, ablate_avoidance=ablate_avoidance, autoreset=False)
    obs = env.reset()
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
        frames["collided"].append(env.last_events.collided[0].copy())
        frames["reflex"].append(env.last_events.reflex[0].copy())
        if terminated[0] or truncated[0]:
            episode = {k: np.asarray(v)[0].item() for k, v in info["episode"].items()}
            return Trajectory(**{k: np.asarray(v) for k, v in frames.items()}, obstacle_radius=radius,
                              episode=episode)
    raise RuntimeError("episode did not end within max_steps")  # the env truncates at max_steps
