"""Pictures of a swarm run from the recorded world truth: a 3D view and a top-down view.

Axes are east, north and up in metres (the local NED of the messages turned upright).
Vehicles: their tracks, start (circle) and end (square); a vehicle that failed (the report's
``uav_failures``) has a black cross where it failed, and its legend entry says "failed at T s".
Obstacles: spheres at their last position with the moving ones' tracks dotted. Targets: stars
at their last position, filled green when found, with the moving ones' tracks (the world
truth's target positions over time, as ``world.jsonl`` records them) dashed red.
matplotlib is optional (the ``train`` / ``plot`` extras): :func:`plots_available` says
whether it can be imported, and the launcher skips the pictures with a warning otherwise.
"""

from __future__ import annotations

import importlib.util
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sitl_bridge.bus.messages import WorldMessage


def plots_available() -> bool:
    return importlib.util.find_spec("matplotlib") is not None


def _enu(ned: np.ndarray) -> np.ndarray:
    """(..., 3) NED metres -> (..., 3) east, north, up metres."""
    return np.stack((ned[..., 1], ned[..., 0], -ned[..., 2]), axis=-1)


def _tracks(messages: Sequence[WorldMessage], n_vehicles: int) -> np.ndarray:
    pos = np.full((len(messages), n_vehicles, 3), np.nan)
    for t, msg in enumerate(messages):
        for v in msg.vehicles:
            if v.uav < n_vehicles:
                pos[t, v.uav] = v.pos_ned_m
    return _enu(pos)


def _obstacle_tracks(messages: Sequence[WorldMessage]) -> np.ndarray:
    n = len(messages[-1].obstacles)
    out = np.full((len(messages), n, 3), np.nan)
    for t, msg in enumerate(messages):
        if len(msg.obstacles) == n:  # (a world without obstacles has none: shape (0, 3))
            out[t] = np.asarray([o.pos_ned_m for o in msg.obstacles], float).reshape(n, 3)
    return _enu(out)


def target_tracks(messages: Sequence[WorldMessage]) -> np.ndarray:
    """(M, T, 3) east, north, up metres: each target's world-truth position in each of the M
    messages (NaN where a message holds a different number of targets than the last one)."""
    n = len(messages[-1].targets) if messages else 0
    out = np.full((len(messages), n, 3), np.nan)
    for t, msg in enumerate(messages):
        if len(msg.targets) == n:
            out[t] = [target.pos_ned_m for target in msg.targets]
    return _enu(out)


def draw_target_tracks(ax, tracks: np.ndarray, three_d: bool, min_travel_m: float = 0.5) -> None:
    """The tracks (M, T, 3) ENU m of the targets that moved more than ``min_travel_m``, dashed."""
    labelled = False
    for k in range(tracks.shape[1]):
        track = tracks[:, k]
        track = track[np.isfinite(track).all(axis=1)]
        if len(track) < 2 or np.ptp(track, axis=0).max() <= min_travel_m:
            continue
        ax.plot(*(track.T if three_d else track[:, :2].T), "--", color="red", linewidth=0.9, alpha=0.7,
                label=None if labelled else "target track")
        labelled = True


def save_trajectory_plots(messages: Sequence[WorldMessage], n_vehicles: int, space_m: tuple[float, float, float],
                          out_dir: str | Path, title: str,
                          failures: Sequence[Mapping[str, Any]] = ()) -> list[Path]:
    """Write ``trajectories_3d.png`` and ``trajectories_top.png``; returns their paths.

    space_m: the scenario box (east, north, up) in metres; failures: the report's
    ``uav_failures`` (``uav``, ``time_s``, ``pos_ned_m`` world NED m), each marked with a cross.
    Needs matplotlib (Agg backend).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not messages:
        raise ValueError("no world messages were recorded: nothing to plot")
    out = Path(out_dir)
    tracks, obstacle_tracks = _tracks(messages, n_vehicles), _obstacle_tracks(messages)
    moving_targets = target_tracks(messages)
    last = messages[-1]
    colors = plt.get_cmap("tab10")
    paths = [out / "trajectories_3d.png", out / "trajectories_top.png"]

    fig = plt.figure(figsize=(8, 7))
    ax = fig.add_subplot(projection="3d")
    u, v = np.mgrid[0:2 * np.pi:16j, 0:np.pi:10j]
    for k, obstacle in enumerate(last.obstacles):
        c = _enu(np.asarray(obstacle.pos_ned_m))
        r = obstacle.radius_m
        ax.plot_surface(c[0] + r * np.cos(u) * np.sin(v), c[1] + r * np.sin(u) * np.sin(v), c[2] + r * np.cos(v),
                        color="grey", alpha=0.35, linewidth=0)
        ax.plot(*obstacle_tracks[:, k].T, ":", color="grey", linewidth=1)
    _draw_vehicles(ax, tracks, colors, three_d=True, failures=failures)
    draw_target_tracks(ax, moving_targets, three_d=True)
    _draw_targets(ax, last, three_d=True)
    exaggeration = max(1.0, min(3.0, 0.3 * max(space_m[0], space_m[1]) / max(space_m[2], 1e-9)))
    ax.set_box_aspect((space_m[0], space_m[1], space_m[2] * exaggeration))
    ax.set(xlim=(0, space_m[0]), ylim=(0, space_m[1]), zlim=(0, space_m[2]), xlabel="east (m)",
           ylabel="north (m)", zlabel=f"up (m, x{exaggeration:.1f})" if exaggeration > 1 else "up (m)", title=title)
    ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize="small")
    fig.savefig(paths[0], dpi=110, bbox_inches="tight")
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7, 7))
    for k, obstacle in enumerate(last.obstacles):
        c = _enu(np.asarray(obstacle.pos_ned_m))
        ax.add_patch(plt.Circle((c[0], c[1]), obstacle.radius_m, color="grey", alpha=0.5))
        ax.plot(obstacle_tracks[:, k, 0], obstacle_tracks[:, k, 1], ":", color="grey", linewidth=1)
    _draw_vehicles(ax, tracks, colors, three_d=False, failures=failures)
    draw_target_tracks(ax, moving_targets, three_d=False)
    _draw_targets(ax, last, three_d=False)
    ax.set(xlim=(0, space_m[0]), ylim=(0, space_m[1]), xlabel="east (m)", ylabel="north (m)",
           title=f"{title} (top view)", aspect="equal")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    fig.savefig(paths[1], dpi=110, bbox_inches="tight")
    plt.close(fig)
    return paths


def _draw_vehicles(ax, tracks: np.ndarray, colors, three_d: bool, failures: Sequence[Mapping[str, Any]] = ()) -> None:
    failed_at = {int(f["uav"]): f for f in failures}
    for i in range(tracks.shape[1]):
        track = tracks[:, i]
        track = track[np.isfinite(track).all(axis=1)]
        if len(track) == 0:
            continue
        dims = (track.T if three_d else track[:, :2].T)
        failure = failed_at.get(i)
        label = f"UAV {i}" if failure is None else f"UAV {i} (failed at {float(failure['time_s']):.0f} s)"
        ax.plot(*dims, color=colors(i % 10), linewidth=1.5, label=label)
        ax.plot(*(track[0] if three_d else track[0, :2]), "o", color=colors(i % 10))
        ax.plot(*(track[-1] if three_d else track[-1, :2]), "s", color=colors(i % 10))
    for k, failure in enumerate(sorted(failed_at.values(), key=lambda f: f["uav"])):
        where = _enu(np.asarray(failure["pos_ned_m"], float))
        ax.plot(*(where if three_d else where[:2]), "x", color="black", markersize=11, markeredgewidth=2.5,
                label="UAV failure" if k == 0 else None)


def _draw_targets(ax, last: WorldMessage, three_d: bool) -> None:
    for found in (True, False):
        pts = np.array([_enu(np.asarray(t.pos_ned_m)) for t in last.targets if t.found == found]).reshape(-1, 3)
        if len(pts) == 0:
            continue
        dims = pts.T if three_d else pts[:, :2].T
        ax.scatter(*dims, marker="*", s=220, c="green" if found else "none", edgecolors="red",
                   label="target (found)" if found else "target (not found)")
