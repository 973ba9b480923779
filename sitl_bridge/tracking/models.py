"""Constant-velocity motion model and position measurement model (local NED metres).

State ``x = [n, e, d, vn, ve, vd]`` (metres, metres per second). Between two timestamps
``dt_s`` apart the state moves as ``x' = F(dt) x + w`` with

    F(dt) = [[I3, dt I3], [0, I3]]

and ``w ~ N(0, Q(dt))`` from the continuous white-noise acceleration model (Bar-Shalom,
Estimation with Applications to Tracking and Navigation, 6.2.2) with power spectral density
``q`` (m^2/s^3) per axis:

    Q(dt) = q [[dt^3/3 I3, dt^2/2 I3], [dt^2/2 I3, dt I3]]

built with :func:`filterpy.common.Q_continuous_white_noise`. Unlike the per-step discrete
model, this one composes over irregular timestamps: Q(a) propagated plus Q(b) equals Q(a+b).
The radar measures position only: ``z = H x + v``, ``H = [I3, 0]``,
``v ~ N(0, sigma^2 I3)``.
"""

from __future__ import annotations

import numpy as np
from filterpy.common import Q_continuous_white_noise

DIM_X = 6
DIM_Z = 3
H_POSITION = np.hstack([np.eye(3), np.zeros((3, 3))])


def cv_transition(dt_s: float) -> np.ndarray:
    """F(dt): the (6, 6) constant-velocity transition over ``dt_s`` seconds."""
    F = np.eye(DIM_X)
    F[0:3, 3:6] = np.eye(3) * dt_s
    return F


def cv_process_noise(dt_s: float, accel_psd_m2_s3: float) -> np.ndarray:
    """Q(dt): the (6, 6) white-noise-acceleration covariance over ``dt_s`` seconds."""
    return Q_continuous_white_noise(dim=2, dt=dt_s, spectral_density=accel_psd_m2_s3,
                                    block_size=3, order_by_dim=False)


def position_noise(sigma_m: float) -> np.ndarray:
    """R: the (3, 3) measurement covariance for a 1-sigma per-axis noise ``sigma_m``."""
    return np.eye(DIM_Z) * sigma_m**2
