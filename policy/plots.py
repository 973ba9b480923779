"""Figures like the paper's, as PNG files (matplotlib, Agg backend).

* Figure 5a/5b: average return and targets found per 100 episodes (``blocks.csv``);
* Figure 6: the training loss per iteration (``metrics.csv``);
* several runs' training success against UAV-steps on one pair of axes (``metrics.csv``), to
  compare learning per UAV-step (for example two trainers' settings on the same seed);
* Figure 7: 3D trajectories of the UAVs, obstacles (spheres where they are at that step)
  and targets (hollow until found) at chosen time steps of one episode;
* Figure 8: the same for a policy trained with ``--ablate-avoidance`` (no r3/r4 rewards, no
  reflex), flown in that ablated world, crashes marked with a red X.

Every function takes plain data (CSV rows, :class:`policy.rollout.Trajectory`) and a path.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import cast

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import ListedColormap

from policy.rollout import Trajectory
from policy.train.metrics_log import column

#: tab10's ten RGB colours: tab10 is a ListedColormap, whose colours it was given as a tuple of RGB tuples
UAV_COLOURS = cast("tuple[tuple[float, float, float], ...]", cast(ListedColormap, plt.get_cmap("tab10")).colors)


def plot_curve(x: np.ndarray, y: np.ndarray, path: Path, title: str, xlabel: str, ylabel: str) -> Path:
    """One line plot (NaN points skipped)."""
    return plot_curves({"": (x, y)}, path, title, xlabel, ylabel)


def plot_curves(series: dict[str, tuple[np.ndarray, np.ndarray]], path: Path, title: str, xlabel: str,
                ylabel: str) -> Path:
    """Line plots overlaid on one axis, one per ``label: (x, y)`` (NaN points skipped; a legend
    when the labels are not empty), e.g. two runs' learning curves."""
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for label, (xs, ys) in series.items():
        x, y = np.asarray(xs, float), np.asarray(ys, float)
        ok = np.isfinite(x) & np.isfinite(y)
        ax.plot(x[ok], y[ok], lw=1.4, label=label or None)
    if any(series):
        ax.legend()
    ax.set(title=title, xlabel=xlabel, ylabel=ylabel)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_learning_curves(blocks: list[dict], metrics: list[dict], out_dir: Path, label: str) -> list[Path]:
    """Figures 5a, 5b and 6 from a run's CSV rows."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    if blocks:
        episodes = column(blocks, "episodes")
        paths.append(plot_curve(episodes, column(blocks, "mean_return"), out_dir / "fig5a_reward.png",
                                f"Average return per 100 episodes ({label})", "episodes", "mean return"))
        paths.append(plot_curve(episodes, column(blocks, "targets_found"), out_dir / "fig5b_targets.png",
                                f"Targets found per 100 episodes ({label})", "episodes", "targets found"))
    if metrics:
        paths.append(plot_curve(column(metrics, "episodes"), column(metrics, "loss"), out_dir / "fig6_loss.png",
                                f"Training loss ({label})", "episodes", "loss"))
    return paths


def success_by_uav_steps(metrics: list[dict], window: int = 5, min_episodes: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """(UAV-steps, training success) per iteration of a run's metrics.csv rows, the success
    averaged over the episodes of the last ``window`` iterations (each iteration weighted by the
    episodes it finished; NaN while they finished fewer than ``min_episodes``)."""
    return episode_mean_by_uav_steps(metrics, "success_rate", window, min_episodes)


def episode_mean_by_uav_steps(metrics: list[dict], key: str, window: int = 5,
                              min_episodes: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """(UAV-steps, the per-episode mean of column ``key``) per iteration, as
    :func:`success_by_uav_steps` averages the success (``key`` e.g. ``targets_found``)."""
    steps = column(metrics, "uav_steps")
    episodes = np.diff(np.concatenate([[0.0], column(metrics, "episodes")]))
    total = np.nan_to_num(column(metrics, key)) * episodes
    kernel = np.ones(window)
    summed = np.convolve(total, kernel)[:len(total)]
    finished = np.convolve(episodes, kernel)[:len(episodes)]
    with np.errstate(invalid="ignore", divide="ignore"):
        return steps, np.where(finished >= max(1, min_episodes), summed / finished, np.nan)


def plot_success_comparison(runs: Sequence[tuple[str, list[dict]]], path: Path, title: str,
                            window: int = 5) -> Path:
    """Training success (left) and targets found per episode (right) against UAV-steps of
    several runs (label, metrics.csv rows), overlaid (:func:`episode_mean_by_uav_steps`): where
    no run succeeds yet, the targets found still show which learns faster."""
    fig, axes = plt.subplots(1, 2, figsize=(12.0, 4.4))
    for label, metrics in runs:
        for ax, key in zip(axes, ("success_rate", "targets_found"), strict=True):
            x, y = episode_mean_by_uav_steps(metrics, key, window)
            ok = np.isfinite(y)
            ax.plot(x[ok] / 1e6, y[ok], lw=1.4, label=label)
    axes[0].set(title=title, xlabel="UAV-steps (millions)", ylabel=f"training success (last {window} iterations)",
                ylim=(-0.02, 1.02))
    axes[1].set(title="Targets found per training episode", xlabel="UAV-steps (millions)",
                ylabel=f"targets found (last {window} iterations)")
    axes[1].set_ylim(bottom=0.0)
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _sphere(ax, centre: np.ndarray, radius: float, colour: str) -> None:
    u, v = np.mgrid[0:2 * np.pi:16j, 0:np.pi:9j]
    ax.plot_wireframe(centre[0] + radius * np.cos(u) * np.sin(v), centre[1] + radius * np.sin(u) * np.sin(v),
                      centre[2] + radius * np.cos(v), color=colour, lw=0.4, alpha=0.6)


def _draw_step(ax, traj: Trajectory, step: int, size: Sequence[float]) -> None:
    for u in range(traj.uav_pos.shape[1]):
        path = traj.uav_pos[: step + 1, u]
        colour = UAV_COLOURS[u % len(UAV_COLOURS)]
        ax.plot(path[:, 0], path[:, 1], path[:, 2], color=colour, lw=1.2)
        ax.scatter(*path[-1], color=colour, s=18, marker="^")
        crashed = np.flatnonzero(traj.collided[: step + 1, u])
        if crashed.size:
            ax.scatter(*traj.uav_pos[crashed[0], u], color="red", s=80, marker="x", linewidths=2)
    for o in range(traj.obstacle_pos.shape[1]):
        _sphere(ax, traj.obstacle_pos[step, o], float(traj.obstacle_radius[o]), "grey")
    found = traj.target_found[step]
    targets = traj.target_pos[step]
    ax.scatter(targets[found, 0], targets[found, 1], targets[found, 2], color="green", s=40, marker="*")
    ax.scatter(targets[~found, 0], targets[~found, 1], targets[~found, 2], facecolors="none",
               edgecolors="green", s=40, marker="o")
    ax.set(xlim=(0, size[0]), ylim=(0, size[1]), zlim=(0, size[2]), xlabel="x (east)", ylabel="y (north)",
           zlabel="z (up)", title=f"step {step}")
    ax.set_box_aspect((size[0], size[1], max(size[2], 0.25 * max(size[:2]))))


def plot_trajectories(traj: Trajectory, steps: Sequence[int], size: Sequence[float], path: Path,
                      title: str) -> Path:
    """One 3D panel per chosen step (clipped to the episode's length)."""
    last = traj.uav_pos.shape[0] - 1
    steps = sorted({min(max(0, int(s)), last) for s in steps})
    fig = plt.figure(figsize=(4.2 * len(steps), 4.4))
    for i, step in enumerate(steps):
        ax = fig.add_subplot(1, len(steps), i + 1, projection="3d")
        _draw_step(ax, traj, step, size)
    ep = traj.episode
    fig.suptitle(f"{title}: found {int(ep['targets_found'])} targets, {int(ep['collisions'])} collisions, "
                 f"{int(ep['steps'])} steps")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def default_steps(traj: Trajectory, panels: int = 5) -> list[int]:
    """Evenly spaced steps from the start to the episode's end (the paper's Figure 7a-e)."""
    last = traj.uav_pos.shape[0] - 1
    return sorted({round(last * i / (panels - 1)) for i in range(panels)})
