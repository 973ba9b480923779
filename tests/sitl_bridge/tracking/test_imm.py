"""The IMM obstacle tracker: switching matrix, known cases against the CV filter, mode
probabilities at a turn-round, velocity measurements, gating, NEES over seeded runs."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from filterpy.common import Q_continuous_white_noise
from scipy.linalg import expm
from scipy.stats import chi2

from sim.scenario import load_scenario
from sitl_bridge.bus.messages import RadarDetection
from sitl_bridge.tracking import ObstacleTracker, TrackerConfig, cv_process_noise
from sitl_bridge.tracking.config import tracker_config_for
from sitl_bridge.tracking.filters import CVFilter, IMMFilter
from sitl_bridge.tracking.models import markov_transition, measurement_model, switching_generator

SIGMA, VEL_SIGMA = 0.5, 0.4


def det(pos, vel=None, sigma=SIGMA, vel_sigma=VEL_SIGMA) -> RadarDetection:
    return RadarDetection("obstacle", tuple(float(v) for v in pos), sigma,
                          None if vel is None else tuple(float(v) for v in vel),
                          None if vel is None else vel_sigma)


# ----------------------------------------------------------------------------- models


def test_process_noise_equals_filterpys_continuous_white_noise():
    for dt, q in [(0.37, 0.8), (1.3, 300.0), (0.01, 1e-3)]:
        np.testing.assert_allclose(cv_process_noise(dt, q), Q_continuous_white_noise(
            dim=2, dt=dt, spectral_density=q, block_size=3, order_by_dim=False), rtol=1e-13)


def test_switching_matrix_is_expm_of_the_sojourn_generator_and_composes():
    for sojourn in ((60.0, 0.5), (60.0, 20.0, 0.5)):
        M = markov_transition(0.7, sojourn)
        np.testing.assert_allclose(M, expm(switching_generator(sojourn) * 0.7), rtol=1e-12)
        np.testing.assert_allclose(M.sum(axis=1), 1.0)
        np.testing.assert_allclose(markov_transition(0.3, sojourn) @ markov_transition(0.4, sojourn), M, rtol=1e-12)
        np.testing.assert_allclose(markov_transition(0.0, sojourn), np.eye(len(sojourn)), atol=1e-15)
    # two modes of equal sojourn tau: P(same mode after dt) = (1 + exp(-2 dt / tau)) / 2
    assert markov_transition(0.5, (4.0, 4.0))[0, 0] == pytest.approx((1 + np.exp(-2 * 0.5 / 4.0)) / 2, rel=1e-12)


def test_measurement_model_with_and_without_velocity():
    H, R = measurement_model(0.5)
    assert H.shape == (3, 6) and np.allclose(R, np.eye(3) * 0.25)
    H, R = measurement_model(0.5, 0.4)
    np.testing.assert_array_equal(H, np.eye(6))
    np.testing.assert_allclose(np.diag(R), [0.25] * 3 + [0.16] * 3)


# ----------------------------------------------------------------------------- known cases


def _feed(filters, rng, n=40, vel_every=3):
    """Drive filters with the same irregular predicts and updates (some with velocity, some missed)."""
    x = np.array([5.0, -3.0, -20.0, 1.2, -0.4, 0.1])
    for k in range(n):
        dt = float(rng.uniform(0.2, 0.8))
        x[:3] += x[3:] * dt
        for f in filters:
            f.predict(dt)
        if k % 7 == 6:
            continue  # a miss
        z = x[:3] + rng.normal(0, SIGMA, 3)
        if k % vel_every == 0:
            z = np.concatenate([z, x[3:] + rng.normal(0, VEL_SIGMA, 3)])
            H, R = measurement_model(SIGMA, VEL_SIGMA)
        else:
            H, R = measurement_model(SIGMA)
        for f in filters:
            f.update(z, H, R)
    return x


def test_imm_of_identical_models_equals_the_cv_filter():
    """Mixing identical models changes nothing: an IMM over (q, q) is the CV filter with q."""
    x0, P0 = np.array([5.0, -3.0, -20.0, 0, 0, 0]), np.diag([0.25] * 3 + [9.0] * 3)
    cv = CVFilter(x0, P0, SIGMA, 0.7)
    imm = IMMFilter(x0, P0, SIGMA, (0.7, 0.7), (10.0, 1.0))
    _feed([cv, imm], np.random.default_rng(4))
    np.testing.assert_allclose(imm.x, cv.x, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(imm.P, cv.P, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(imm.mode_probs, [10 / 11, 1 / 11], rtol=1e-9)  # equal likelihoods: stationary


def test_imm_on_a_straight_truth_stays_close_to_a_low_noise_cv_filter():
    """On a constant-velocity truth the IMM sits in its quiet model, and its estimate is that
    of a low-noise CV filter: mixing with the manoeuvre model leaks about q = 0.1 m^2/s^3
    into the q = 0 model (measured: a q = 1e-9 filter's estimate is 0.4 m away, q = 0.1's
    0.08 m), and it is no less accurate than the default CV filter (q = 0.5)."""
    x0, P0 = np.array([5.0, -3.0, -20.0, 0, 0, 0]), np.diag([0.25] * 3 + [9.0] * 3)
    gaps, err_imm, err_cv = [], [], []
    for seed in range(10):
        low, default = CVFilter(x0, P0, SIGMA, 0.1), CVFilter(x0, P0, SIGMA, 0.5)
        imm = IMMFilter(x0, P0, SIGMA, (0.0, 300.0), (60.0, 0.5))
        x = _feed([low, default, imm], np.random.default_rng(seed), n=80)
        assert imm.mode_probs[1] < 0.01
        gaps.append(np.linalg.norm(imm.x[:3] - low.x[:3]))
        err_imm.append(np.sum((imm.x[:3] - x[:3]) ** 2))
        err_cv.append(np.sum((default.x[:3] - x[:3]) ** 2))
    assert np.mean(gaps) < 0.25 * SIGMA, gaps
    assert np.mean(err_imm) < np.mean(err_cv)


def test_imm_prediction_equals_its_predict_and_changes_nothing():
    x0, P0 = np.zeros(6), np.diag([0.25] * 3 + [4.0] * 3)
    imm = IMMFilter(x0, P0, SIGMA, (0.0, 0.5, 300.0), (60.0, 20.0, 0.5))
    _feed([imm], np.random.default_rng(6), n=12)
    before = (imm.x.copy(), imm.P.copy(), imm.mode_probs.copy())
    x_pred, P_pred = imm.prediction(0.8)
    np.testing.assert_array_equal(imm.x, before[0])
    np.testing.assert_array_equal(imm.mode_probs, before[2])
    moved = copy.deepcopy(imm)
    moved.predict(0.8)
    np.testing.assert_allclose(x_pred, moved.x, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(P_pred, moved.P, rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(moved.mode_probs, before[2] @ markov_transition(0.8, imm.sojourn_s), rtol=1e-12)


# ----------------------------------------------------------------------------- turn-round


def _patrol_run(config: TrackerConfig, with_velocity: bool, seed: int = 3):
    """A 1.6 m/s obstacle that turns round instantly at t = 20.2 s, scanned at 2 Hz: the
    manoeuvre probability of the confirmed track nearest the truth per scan, and the ids of
    those tracks."""
    rng = np.random.default_rng(seed)
    tracker = ObstacleTracker(config)
    v = np.array([0.0, 1.6, 0.0])
    probs, ids = [], set()
    for k in range(60):
        t = 0.5 * k
        pos = np.array([10.0, 0.0, -20.0]) + (v * t if t < 20.2 else v * 20.2 - v * (t - 20.2))
        vel = v if t < 20.2 else -v
        z = pos + rng.normal(0, SIGMA, 3)
        tracker.update(t, [det(z, vel + rng.normal(0, VEL_SIGMA, 3) if with_velocity else None)])
        confirmed = tracker.tracks()
        if not confirmed:
            probs.append(np.nan)
            continue
        best = min(confirmed, key=lambda e: float(np.linalg.norm(e.pos_m - pos)))
        probs.append(best.mode_probs[-1])
        ids.add(best.track_id)
    return np.array(probs), ids


@pytest.mark.parametrize("with_velocity", [True, False])
def test_mode_probability_moves_to_the_manoeuvre_model_at_a_turn_round(with_velocity):
    cfg = TrackerConfig(imm_accel_psd_m2_s3=(0.0, 300.0), imm_sojourn_s=(60.0, 0.5))
    probs, ids = _patrol_run(cfg, with_velocity)
    first_after = 41  # t = 20.5 s
    quiet = np.nanmax(probs[20:first_after])
    assert quiet < 0.01  # quiet on the straight leg
    if with_velocity:  # the velocity innovation is decisive at once
        assert probs[first_after] > 0.5, probs[38:48]
    else:  # one position innovation is weaker evidence: a peak, then the corrected quiet model fits again
        assert max(probs[first_after:first_after + 3]) > max(0.2, 100 * quiet), probs[38:48]
    assert probs[-1] < 0.01  # and quiet again on the way back
    assert len(ids) == 1  # the track survived the turn-round


def test_combined_gating_loses_the_track_at_a_turn_round_that_per_model_gating_keeps():
    """Why the gate is the union of the models' gates: the combined estimate of a quiet track
    is as sure as the quiet model, and a reversal falls outside it."""
    base = dict(imm_accel_psd_m2_s3=(0.0, 300.0), imm_sojourn_s=(60.0, 0.5))
    breaks = {}
    for gating in ("models", "combined"):
        breaks[gating] = sum(len(_patrol_run(TrackerConfig(gating=gating, **base), False, seed)[1]) - 1
                             for seed in range(6))
    assert breaks["models"] == 0 and breaks["combined"] >= 3, breaks


def test_velocity_measurement_is_used_in_the_update():
    tracker = ObstacleTracker(TrackerConfig(confirm_hits=1, confirm_window=1))
    tracker.update(0.0, [det((0, 0, 0))])  # no velocity: prior 0 +- 3 m/s
    tracker.update(0.5, [det((0.5, 0, 0), vel=(1.0, 0.0, 0.0))])
    (with_vel,) = tracker.tracks()
    off = ObstacleTracker(TrackerConfig(confirm_hits=1, confirm_window=1, use_velocity=False))
    off.update(0.0, [det((0, 0, 0))])
    off.update(0.5, [det((0.5, 0, 0), vel=(1.0, 0.0, 0.0))])
    (without,) = off.tracks()
    assert with_vel.vel_m_s[0] == pytest.approx(1.0, abs=0.1)
    assert with_vel.state_cov[3, 3] < 0.2 < without.state_cov[3, 3]


def test_manoeuvre_noise_is_capped_in_the_gate():
    """A 16 m/s jump is gated out with the default cap and accepted without it."""
    for cap, expect in ((30.0, 0), (1e9, 1)):
        tracker = ObstacleTracker(TrackerConfig(confirm_hits=2, confirm_window=3, gate_accel_psd_m2_s3=cap))
        for k in range(3):
            tracker.update(k * 0.5, [det((10.0, 0.0, -20.0))])
        assert tracker.update(1.5, [det((10.0, 8.0, -20.0))]).associated == expect


# ----------------------------------------------------------------------------- consistency


def test_imm_nees_on_the_paper_patrol_is_inside_the_chi_square_band():
    """20 seeded runs of the paper's patrolling obstacle (radar with velocity): mean NEES of
    the full state and of the position inside the 95% band of a 20-run mean, RMSE under the
    radar sigma per axis and in 3D, no track lost. The CV filter on position-only scans
    fails the same check (so it can fail)."""
    from sitl_bridge.tools.bench.tracking_bench import _moving_obstacle_case

    sc = load_scenario("paper")
    n_runs = 20
    imm = _moving_obstacle_case(sc, n_runs, 0, tracker_config_for(sc), 150, with_velocity=True)
    lo6, hi6 = chi2.ppf([0.025, 0.975], 6 * n_runs) / n_runs
    lo3, hi3 = chi2.ppf([0.025, 0.975], 3 * n_runs) / n_runs
    assert lo6 <= imm["nees_mean"] <= hi6, imm
    assert lo3 <= imm["pos_nees_mean"] <= hi3, imm
    assert imm["nees_fraction_of_scans_in_band"] > 0.75
    assert imm["rmse_3d_m"] < imm["sigma_m"] and imm["track_breaks_per_run"] == 0.0
    cv = _moving_obstacle_case(sc, n_runs, 0, tracker_config_for(sc, model="cv"), 150, with_velocity=False)
    assert not lo6 <= cv["nees_mean"] <= hi6 and cv["nees_fraction_of_scans_in_band"] < 0.5, cv


# ----------------------------------------------------------------------------- configuration


def test_tracker_config_fits_the_model_set_to_the_scenario():
    paper = tracker_config_for(load_scenario("paper"))
    assert paper.model == "imm" and paper.imm_accel_psd_m2_s3 == (0.0, 300.0)
    walk = tracker_config_for(load_scenario("paper-random"))
    assert walk.imm_accel_psd_m2_s3 == pytest.approx((0.0, 0.48, 300.0))  # 2 m/s turning 0.3 rad per 0.5 s
    assert len(walk.imm_sojourn_s) == 3
    assert tracker_config_for(load_scenario("paper"), model="cv").model == "cv"


def test_config_rejects_bad_imm_settings_by_name():
    for kwargs, name in [({"model": "kalman"}, "model"), ({"gating": "x"}, "gating"),
                         ({"imm_accel_psd_m2_s3": (0.0, -1.0)}, "imm_accel_psd_m2_s3"),
                         ({"imm_sojourn_s": (1.0, 0.0, 2.0)}, "imm_sojourn_s"),
                         ({"imm_accel_psd_m2_s3": (0.0,), "imm_sojourn_s": (1.0,)}, "imm_accel_psd_m2_s3"),
                         ({"imm_accel_psd_m2_s3": (0.0, 1.0)}, "imm_sojourn_s"),
                         ({"use_velocity": 1}, "use_velocity"), ({"gate_accel_psd_m2_s3": 0.0}, "gate_accel")]:
        with pytest.raises(ValueError, match=name):
            TrackerConfig(**kwargs)
    assert TrackerConfig(imm_accel_psd_m2_s3=[0.0, 5.0], imm_sojourn_s=[9.0, 1.0]).imm_sojourn_s == (9.0, 1.0)
