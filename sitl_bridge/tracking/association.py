"""Gating and data association of detections to tracks.

Gating: a detection may update a track only when the squared Mahalanobis distance of its
innovation, d^2 = y' S^-1 y, lies inside the chi-square quantile of the gate probability
(3 degrees of freedom for a 3D position: 11.34 at 99%), computed as scipy.stats.chi2.ppf
computes it (``2 * gammaincinv(dof / 2, p)``, ``chi2_gen._ppf`` in
scipy/stats/_continuous_distns.py) with scipy.special, so that the agent does not load
scipy.stats (:mod:`.lean_imports`).

Association: global nearest neighbour (GNN), solved exactly with
:func:`scipy.optimize.linear_sum_assignment` (scipy is a dependency of filterpy; imported through
:mod:`.lean_imports`): among the
assignments that pair as many gated (track, detection) couples as possible, the one with the
least total d^2. ``method="nearest"`` is the greedy alternative (smallest d^2 first).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sitl_bridge.tracking.lean_imports import gammaincinv, linear_sum_assignment

ASSOCIATION_METHODS = ("gnn", "nearest")


def gate_threshold(gate_prob: float, dof: int = 3) -> float:
    """The d^2 gate: chi-square quantile ``gate_prob`` with ``dof`` degrees of freedom."""
    if not 0.0 < gate_prob < 1.0:
        raise ValueError(f"gate_prob must lie in (0, 1), got {gate_prob!r}")
    return float(2.0 * gammaincinv(dof / 2.0, gate_prob))


@dataclass(frozen=True)
class Association:
    """pairs: (track index, detection index); the rest are left unassigned."""

    pairs: tuple[tuple[int, int], ...]
    unassigned_tracks: tuple[int, ...]
    unassigned_detections: tuple[int, ...]


def associate(d2: np.ndarray, gate: float, method: str = "gnn") -> Association:
    """Assign detections to tracks from the (n_tracks, n_detections) matrix of squared
    Mahalanobis distances; pairs with d^2 > gate are never made."""
    d2 = np.asarray(d2, dtype=float)
    n_tracks, n_dets = d2.shape
    if method == "gnn":
        pairs = _gnn(d2, gate)
    elif method == "nearest":
        pairs = _greedy(d2, gate)
    else:
        raise ValueError(f"association method must be one of {list(ASSOCIATION_METHODS)}, got {method!r}")
    used_t = {t for t, _ in pairs}
    used_d = {d for _, d in pairs}
    return Association(pairs=tuple(sorted(pairs)),
                       unassigned_tracks=tuple(t for t in range(n_tracks) if t not in used_t),
                       unassigned_detections=tuple(d for d in range(n_dets) if d not in used_d))


def _gnn(d2: np.ndarray, gate: float) -> list[tuple[int, int]]:
    if d2.size == 0:
        return []
    inside = np.isfinite(d2) & (d2 <= gate)
    if not inside.any():
        return []
    # A pair outside the gate costs more than every gated pair together, so the solver first
    # maximises the number of gated pairs and then minimises their total distance.
    big = (float(np.sum(d2[inside])) + 1.0) * 2.0
    cost = np.where(inside, d2, big)
    rows, cols = linear_sum_assignment(cost)
    return [(int(r), int(c)) for r, c in zip(rows, cols, strict=True) if inside[r, c]]


def _greedy(d2: np.ndarray, gate: float) -> list[tuple[int, int]]:
    order = np.argsort(d2, axis=None, kind="stable")
    used_t: set[int] = set()
    used_d: set[int] = set()
    pairs = []
    for flat in order:
        t, d = divmod(int(flat), d2.shape[1])
        if not d2[t, d] <= gate:
            break
        if t not in used_t and d not in used_d:
            pairs.append((t, d))
            used_t.add(t)
            used_d.add(d)
    return pairs
