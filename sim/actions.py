"""Action sets: how a policy's choice becomes a per-step displacement.

The paper (Table 2) gives five actions as (omega, phi) pairs. Read with the standard
spherical convention, omega the azimuth in the XOY plane measured from +X and phi the polar
angle from +Z, the unit direction is ``(sin phi cos omega, sin phi sin omega, cos phi)``:

    a1 = (pi/2, pi/2) -> +Y      a2 = (0, pi/2)  -> +X      a3 = (pi, pi/2) -> -X
    a4 = (pi/2, 0)    -> +Z      a5 = (pi/2, pi) -> -Z

Each is flown at |V| (Table 1: 0.2 world units per step). Note that eq. 5 of the paper writes
the components with phi as an elevation angle; taken literally it would make a4 = (0, 0, 0)
and a1 = (0, 0, 1), which does not give five distinct moves, so we use the spherical reading
above (it turns Table 2 into five distinct axis moves, as the paper's figures show).

Sets (chosen per scenario by ``uav.action_set``):

- ``paper5``: the five moves above (no -Y, no hover: the paper's targets lie north).
- ``axis6+hover``: +X, -X, +Y, -Y, +Z, -Z and hover (index 6).
- ``continuous``: a velocity vector in world units per step, clipped to the speed limit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

PAPER5_ANGLES_RAD = np.array(
    [[np.pi / 2, np.pi / 2], [0.0, np.pi / 2], [np.pi, np.pi / 2], [np.pi / 2, 0.0], [np.pi / 2, np.pi]]
)


def spherical_to_unit(omega_rad: np.ndarray, phi_rad: np.ndarray) -> np.ndarray:
    """Unit vectors (..., 3) from azimuth omega (from +X in XOY) and polar angle phi (from +Z)."""
    sin_phi = np.sin(phi_rad)
    unit = np.stack([sin_phi * np.cos(omega_rad), sin_phi * np.sin(omega_rad), np.cos(phi_rad)], axis=-1)
    unit[np.abs(unit) < 1e-12] = 0.0
    return unit


@dataclass(frozen=True)
class ActionSet:
    """A set of moves. ``directions`` is (n, 3) unit (or zero, for hover) vectors in the world
    frame; ``n`` is None for the continuous set."""

    name: str
    directions: np.ndarray | None

    @property
    def n(self) -> int | None:
        return None if self.directions is None else len(self.directions)

    @property
    def is_discrete(self) -> bool:
        return self.directions is not None

    def displacement(self, actions: np.ndarray, speed: float) -> np.ndarray:
        """World-frame displacement per step, (..., 3), for a batch of actions.

        Discrete sets take integer actions of shape (...,) in [0, n); the continuous set takes
        (..., 3) velocities in world units per step, clipped to ``speed`` in norm (NaN -> 0).
        """
        if self.directions is not None:
            index = np.asarray(actions)
            if index.dtype.kind not in "iu":
                raise ValueError(f"action set '{self.name}' takes integer actions, got dtype {index.dtype}")
            if index.size and (index.min() < 0 or index.max() >= len(self.directions)):
                raise ValueError(f"action out of range for '{self.name}' (0..{len(self.directions) - 1})")
            return self.directions[index] * speed
        velocity = np.nan_to_num(np.asarray(actions, dtype=np.float64), nan=0.0, posinf=0.0, neginf=0.0)
        if velocity.shape[-1:] != (3,):
            raise ValueError(f"continuous actions must have a last axis of 3, got shape {velocity.shape}")
        norm = np.linalg.norm(velocity, axis=-1, keepdims=True)
        scale = np.minimum(1.0, speed / np.maximum(norm, 1e-12))
        return velocity * scale


_AXIS6_HOVER = np.array(
    [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1], [0, 0, 0]], dtype=np.float64
)

ACTION_SETS: dict[str, ActionSet] = {
    "paper5": ActionSet("paper5", spherical_to_unit(PAPER5_ANGLES_RAD[:, 0], PAPER5_ANGLES_RAD[:, 1])),
    "axis6+hover": ActionSet("axis6+hover", _AXIS6_HOVER),
    "continuous": ActionSet("continuous", None),
}


def action_set_for(name: str) -> ActionSet:
    """The action set called ``name`` (paper5, axis6+hover or continuous)."""
    try:
        return ACTION_SETS[name]
    except KeyError:
        raise ValueError(f"unknown action set '{name}': choose one of {sorted(ACTION_SETS)}") from None


def nearest_discrete_action(action_set: ActionSet, displacement: np.ndarray) -> np.ndarray:
    """Index of the discrete move best aligned with each desired displacement (..., 3).

    Used by baselines that plan in continuous space. A zero displacement maps to hover when
    the set has one, otherwise to the best-aligned move.
    """
    if action_set.directions is None:
        raise ValueError("nearest_discrete_action needs a discrete action set")
    scores = displacement @ action_set.directions.T
    hover = np.flatnonzero(~action_set.directions.any(axis=1))
    choice = np.argmax(scores, axis=-1)
    if hover.size:
        still = np.linalg.norm(displacement, axis=-1) < 1e-9
        choice = np.where(still, hover[0], choice)
    return choice
