"""Per-track state estimators over irregular timestamps: one constant-velocity Kalman filter
(``cv``) or an interacting multiple model filter (``imm``) over constant-velocity models that
differ in process noise (quiet motion and manoeuvres), both from filterpy.

Both expose the same small interface to :mod:`.track`: the combined state ``x`` (6,) and
covariance ``P`` (6, 6) in local NED metres and metres per second, ``predict(dt_s)`` (F, Q
and, for the IMM, the switching matrix rebuilt for the interval), ``prediction(dt_s)`` (the
same without changing the filter), ``update(z, H, R)`` and ``mode_probs`` (n_modes,).

The IMM (Bar-Shalom, Li and Kirubarajan, Estimation with Applications to Tracking and
Navigation, 11.6.6) is filterpy's :class:`~filterpy.kalman.IMMEstimator` with two additions
that irregular scans and missed detections need: the switching matrix M(dt) is set, and the
mixing probabilities recomputed from it, before each prediction; and after a prediction the
mode probabilities are the predicted ones (``cbar``), so the combined prior, which gating
uses, and a prediction that no detection follows (a miss) both weight the models as the
Markov chain says.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sitl_bridge.tracking.lean_imports import IMMEstimator, KalmanFilter
from sitl_bridge.tracking.models import (
    DIM_X,
    DIM_Z,
    H_POSITION,
    cv_process_noise,
    cv_transition,
    markov_transition,
    position_noise,
)


class GaussianLikelihoodKF(KalmanFilter):
    """filterpy's KalmanFilter whose measurement log-likelihood, log N(y; 0, S), is computed
    from the innovation and the S^-1 its update already made (filterpy evaluates it through
    scipy.stats.multivariate_normal, ~0.15 ms a call, per model per scan)."""

    _log_likelihood: float | None  # filterpy's cache, reset to None by each update

    @property
    def log_likelihood(self) -> float:
        if self._log_likelihood is None:
            y = self.y.reshape(-1)
            _sign, logdet = np.linalg.slogdet(self.S)
            self._log_likelihood = -0.5 * float(y @ self.SI @ y + logdet + y.size * _LOG_2PI)
        return self._log_likelihood


_LOG_2PI = float(np.log(2.0 * np.pi))


def _kalman_filter(x0: np.ndarray, P0: np.ndarray, R: np.ndarray) -> KalmanFilter:
    kf = GaussianLikelihoodKF(dim_x=DIM_X, dim_z=DIM_Z)
    kf.x = np.asarray(x0, dtype=float).reshape(DIM_X, 1).copy()
    kf.P = np.asarray(P0, dtype=float).copy()
    kf.H = H_POSITION.copy()
    kf.R = R.copy()
    return kf


class CVFilter:
    """One constant-velocity KalmanFilter with white-noise acceleration PSD ``accel_psd_m2_s3``."""

    def __init__(self, x0: np.ndarray, P0: np.ndarray, pos_sigma_m: float, accel_psd_m2_s3: float) -> None:
        self.kf = _kalman_filter(x0, P0, position_noise(pos_sigma_m))
        self.accel_psd_m2_s3 = accel_psd_m2_s3
        self.predicted_dt_s = 0.0

    @property
    def x(self) -> np.ndarray:
        return self.kf.x[:, 0]

    @property
    def P(self) -> np.ndarray:  # noqa: N802 (filterpy and textbook name)
        return self.kf.P

    @property
    def mode_probs(self) -> np.ndarray:
        return np.ones(1)

    def model_priors(self, gate_psd_m2_s3: float = np.inf) -> list[tuple[np.ndarray, np.ndarray]]:
        """(x (6,), P (6, 6)) of each model (here the one filter); see :func:`_capped`."""
        return [(self.x, _capped(self.P, self.predicted_dt_s, self.accel_psd_m2_s3, gate_psd_m2_s3))]

    def predict(self, dt_s: float) -> None:
        self.kf.predict(F=cv_transition(dt_s), Q=cv_process_noise(dt_s, self.accel_psd_m2_s3))
        self.predicted_dt_s += dt_s

    def prediction(self, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        x, P = self.kf.get_prediction(F=cv_transition(dt_s), Q=cv_process_noise(dt_s, self.accel_psd_m2_s3))
        return x[:, 0], P

    def update(self, z: np.ndarray, H: np.ndarray, R: np.ndarray) -> None:
        self.kf.update(np.asarray(z, dtype=float).reshape(-1, 1), R=R, H=H)
        self.predicted_dt_s = 0.0


def _capped(P: np.ndarray, dt_s: float, psd_m2_s3: float, cap_m2_s3: float) -> np.ndarray:
    """A prior covariance P whose last prediction (over ``dt_s``, exact also over several
    predictions since Q composes) added Q(dt, psd), with that process noise counted at
    most at ``cap_m2_s3``: P - Q(dt, psd) + Q(dt, min(psd, cap)). Gating uses it."""
    if psd_m2_s3 <= cap_m2_s3 or dt_s <= 0.0:
        return P
    return P + cv_process_noise(dt_s, cap_m2_s3 - psd_m2_s3)


class TimedIMMEstimator(IMMEstimator):
    """filterpy's IMMEstimator whose switching matrix is set for each prediction interval."""

    def predict_interval(self, M: np.ndarray, F: np.ndarray, Qs: Sequence[np.ndarray]) -> None:
        """Mix with this interval's switching matrix ``M`` (n, n), predict model i with
        (``F``, ``Qs[i]``), and leave the predicted mode probabilities in ``mu``."""
        self.M = M
        self._compute_mixing_probabilities()
        for f, Q in zip(self.filters, Qs, strict=True):
            f.F, f.Q = F, Q
        self.predict()
        self.mu = self.cbar.copy()
        self._compute_state_estimate()
        self.x_prior, self.P_prior = self.x.copy(), self.P.copy()

    def set_measurement(self, H: np.ndarray, R: np.ndarray) -> None:
        """The next update's measurement model in every model filter."""
        for f in self.filters:
            f.dim_z, f.H, f.R = H.shape[0], H, R


class IMMFilter:
    """IMM over constant-velocity models with white-noise acceleration PSDs
    ``accel_psd_m2_s3`` (one per mode, m^2/s^3) and expected sojourn times ``sojourn_s`` (s).
    A new track starts with every model at (x0, P0) and the chain's stationary mode
    probabilities (proportional to the sojourn times)."""

    def __init__(self, x0: np.ndarray, P0: np.ndarray, pos_sigma_m: float,
                 accel_psd_m2_s3: Sequence[float], sojourn_s: Sequence[float]) -> None:
        if len(accel_psd_m2_s3) != len(sojourn_s) or len(sojourn_s) < 2:
            raise ValueError("an IMM needs one sojourn time per model and at least 2 models, got "
                             f"{len(accel_psd_m2_s3)} PSDs and {len(sojourn_s)} sojourn times")
        self.accel_psd_m2_s3 = tuple(float(q) for q in accel_psd_m2_s3)
        self.sojourn_s = tuple(float(t) for t in sojourn_s)
        R = position_noise(pos_sigma_m)
        filters = [_kalman_filter(x0, P0, R) for _ in self.accel_psd_m2_s3]
        mu = np.asarray(self.sojourn_s) / sum(self.sojourn_s)
        self.imm = TimedIMMEstimator(filters, mu, markov_transition(0.0, self.sojourn_s))
        self.predicted_dt_s = 0.0

    @property
    def kf(self) -> IMMEstimator:
        return self.imm

    @property
    def x(self) -> np.ndarray:
        return self.imm.x[:, 0]

    @property
    def P(self) -> np.ndarray:  # noqa: N802 (filterpy and textbook name)
        return self.imm.P

    @property
    def mode_probs(self) -> np.ndarray:
        return self.imm.mu

    def model_priors(self, gate_psd_m2_s3: float = np.inf) -> list[tuple[np.ndarray, np.ndarray]]:
        """(x (6,), P (6, 6)) of each model filter (its prior after :meth:`predict`), the
        process noise of the last prediction counted at most at ``gate_psd_m2_s3``."""
        return [(f.x[:, 0], _capped(f.P, self.predicted_dt_s, q, gate_psd_m2_s3))
                for f, q in zip(self.imm.filters, self.accel_psd_m2_s3, strict=True)]

    def predict(self, dt_s: float) -> None:
        unit_Q = cv_process_noise(dt_s, 1.0)
        self.imm.predict_interval(markov_transition(dt_s, self.sojourn_s), cv_transition(dt_s),
                                  [unit_Q * q for q in self.accel_psd_m2_s3])
        self.predicted_dt_s = dt_s  # mixing re-spreads the models, so only the last one counts

    def prediction(self, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        """The combined prior at ``dt_s`` ahead (the IMM's mixing, per-model prediction and
        combination, as :meth:`predict` does) without changing the filter."""
        M = markov_transition(dt_s, self.sojourn_s)
        mu = self.imm.mu
        cbar = mu @ M
        omega = M * mu[:, None] / cbar[None, :]  # omega[i, j]: weight of model i in model j's mix
        xs = np.stack([f.x[:, 0] for f in self.imm.filters])  # (n, 6)
        Ps = np.stack([f.P for f in self.imm.filters])  # (n, 6, 6)
        F = cv_transition(dt_s)
        x_out = np.zeros(DIM_X)
        preds = []
        for j, q in enumerate(self.accel_psd_m2_s3):
            x0 = omega[:, j] @ xs
            d = xs - x0
            P0 = np.einsum("i,ikl->kl", omega[:, j], Ps + d[:, :, None] * d[:, None, :])
            xj, Pj = F @ x0, F @ P0 @ F.T + cv_process_noise(dt_s, q)
            preds.append((xj, Pj))
            x_out += cbar[j] * xj
        P_out = np.zeros((DIM_X, DIM_X))
        for (xj, Pj), c in zip(preds, cbar, strict=True):
            d = xj - x_out
            P_out += c * (Pj + np.outer(d, d))
        return x_out, P_out

    def update(self, z: np.ndarray, H: np.ndarray, R: np.ndarray) -> None:
        self.imm.set_measurement(H, R)
        self.imm.update(np.asarray(z, dtype=float).reshape(-1, 1))
        self.predicted_dt_s = 0.0


TrackFilter = CVFilter | IMMFilter
