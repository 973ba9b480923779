"""Constant-velocity motion model and position measurement model (local NED metres).

State ``x = [n, e, d, vn, ve, vd]`` (metres, metres per second). Between two timestamps
``dt_s`` apart the state moves as ``x' = F(dt) x + w`` with

    F(dt) = [[I3, dt I3], [0, I3]]

and ``w ~ N(0, Q(dt))`` from the continuous white-noise acceleration model (Bar-Shalom,
Estimation with Applications to Tracking and Navigation, 6.2.2) with power spectral density
``q`` (m^2/s^3) per axis:

    Q(dt) = q [[dt^3/3 I3, dt^2/2 I3], [dt^2/2 I3, dt I3]]

as :func:`filterpy.common.Q_continuous_white_noise` builds it. Unlike the per-step discrete
model, this one composes over irregular timestamps: Q(a) propagated plus Q(b) equals Q(a+b).
The radar measures position, ``z = H x + v`` with ``H = [I3, 0]`` and
``v ~ N(0, sigma^2 I3)``, and, when it reports one with its noise, velocity too (a Doppler
radar's or a tracking radar's): then ``z = [pos, vel]``, ``H = I6`` and
``R = diag(sigma_p^2 I3, sigma_v^2 I3)`` (:func:`measurement_model`).

Mode switching of the interacting multiple model (IMM) filter is a continuous-time Markov
chain given by the expected sojourn time ``tau_i`` of each mode (seconds): mode i is left at
rate ``1/tau_i``, to each other mode alike. Over ``dt_s`` the switching matrix is
``M(dt) = expm(L dt)`` with generator ``L`` (:func:`markov_transition`, rows sum to 1:
``M[i, j]`` = P(mode j at the end | mode i at the start), filterpy's convention). Like Q(dt),
it composes over irregular timestamps: M(a) M(b) = M(a + b).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sitl_bridge.tracking.lean_imports import expm

DIM_X = 6
DIM_Z = 3
H_POSITION = np.hstack([np.eye(3), np.zeros((3, 3))])
#: Which term of Q each (6, 6) entry holds: 0 none, 1 dt^3/3, 2 dt^2/2, 3 dt.
_Q_PATTERN = np.kron(np.array([[1, 2], [2, 3]]), np.eye(3, dtype=int))


def cv_transition(dt_s: float) -> np.ndarray:
    """F(dt): the (6, 6) constant-velocity transition over ``dt_s`` seconds."""
    F = np.eye(DIM_X)
    F[0:3, 3:6] = np.eye(3) * dt_s
    return F


def cv_process_noise(dt_s: float, accel_psd_m2_s3: float) -> np.ndarray:
    """Q(dt): the (6, 6) white-noise-acceleration covariance over ``dt_s`` seconds (the
    closed form of filterpy's ``Q_continuous_white_noise(dim=2, block_size=3,
    order_by_dim=False)``, without its per-call bookkeeping: this runs per model per scan)."""
    terms = np.array([0.0, dt_s**3 / 3.0, dt_s**2 / 2.0, dt_s]) * accel_psd_m2_s3
    return terms[_Q_PATTERN]


def position_noise(sigma_m: float) -> np.ndarray:
    """R: the (3, 3) measurement covariance for a 1-sigma per-axis noise ``sigma_m``."""
    return np.eye(DIM_Z) * sigma_m**2


def measurement_model(pos_sigma_m: float, vel_sigma_m_s: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(H, R) of a detection: position only, (3, 6) and (3, 3), or with a measured velocity of
    1-sigma ``vel_sigma_m_s`` per axis, (6, 6) and (6, 6)."""
    if vel_sigma_m_s is None:
        return H_POSITION, position_noise(pos_sigma_m)
    return np.eye(DIM_X), np.diag([pos_sigma_m**2] * 3 + [vel_sigma_m_s**2] * 3)


def switching_generator(sojourn_s: Sequence[float]) -> np.ndarray:
    """L: the (n, n) rate matrix of modes with expected sojourn times ``sojourn_s`` (s)."""
    n = len(sojourn_s)
    if n < 2:
        raise ValueError(f"a switching model needs at least 2 modes, got {n}")
    rates = 1.0 / np.asarray(sojourn_s, dtype=float)
    gen = np.repeat((rates / (n - 1))[:, None], n, axis=1)
    np.fill_diagonal(gen, -rates)
    return gen


def markov_transition(dt_s: float, sojourn_s: Sequence[float]) -> np.ndarray:
    """M(dt): the (n, n) mode switching matrix over ``dt_s`` seconds (rows sum to 1)."""
    if len(sojourn_s) == 2:  # closed form of expm for two modes
        a, b = 1.0 / float(sojourn_s[0]), 1.0 / float(sojourn_s[1])
        decay = np.exp(-(a + b) * dt_s)
        return np.array([[b + a * decay, a - a * decay], [b - b * decay, a + b * decay]]) / (a + b)
    return expm(switching_generator(sojourn_s) * dt_s)
