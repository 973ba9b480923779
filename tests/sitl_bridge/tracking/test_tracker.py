"""Obstacle tracker: closed forms, gating, association, track management, accuracy, NEES."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chi2

from sitl_bridge.bus.messages import RadarDetection, RadarMessage
from sitl_bridge.tracking import (
    CONFIRMED,
    TENTATIVE,
    ObstacleTracker,
    TrackerConfig,
    associate,
    cv_process_noise,
    cv_transition,
    gate_threshold,
)
from sitl_bridge.tracking.management import initiate
from sitl_bridge.tracking.track import predict, update


def det(pos, sigma=0.5, radius=None, kind="obstacle", vel=None, vel_sigma=None) -> RadarDetection:
    return RadarDetection(kind, tuple(float(v) for v in pos), sigma, vel_ned_m_s=vel,
                          vel_sigma_m_s=vel_sigma, radius_m=radius)


# ----------------------------------------------------------------------------- closed forms


def test_transition_and_process_noise_match_the_closed_form():
    dt, q = 0.37, 0.8
    F = cv_transition(dt)
    expected_F = np.eye(6)
    for i in range(3):
        expected_F[i, i + 3] = dt
    np.testing.assert_allclose(F, expected_F)
    Q = cv_process_noise(dt, q)
    expected_Q = np.zeros((6, 6))
    for i in range(3):
        expected_Q[i, i] = q * dt**3 / 3
        expected_Q[i, i + 3] = expected_Q[i + 3, i] = q * dt**2 / 2
        expected_Q[i + 3, i + 3] = q * dt
    np.testing.assert_allclose(Q, expected_Q, rtol=1e-12, atol=1e-15)


def test_process_noise_composes_over_split_intervals():
    q, a, b = 1.3, 0.2, 0.55
    Fb = cv_transition(b)
    np.testing.assert_allclose(Fb @ cv_process_noise(a, q) @ Fb.T + cv_process_noise(b, q),
                               cv_process_noise(a + b, q), rtol=1e-12)


def test_one_predict_update_equals_hand_computed_kalman_equations():
    cfg = TrackerConfig(model="cv", accel_psd_m2_s3=0.7, init_vel_sigma_m_s=2.0)
    track = initiate(1, det((10.0, 20.0, -5.0), sigma=0.4), 100.0, cfg)
    x0, P0 = track.kf.x[:, 0].copy(), track.kf.P.copy()
    np.testing.assert_allclose(x0, [10, 20, -5, 0, 0, 0])
    np.testing.assert_allclose(P0, np.diag([0.16] * 3 + [4.0] * 3))

    dt, z, sigma = 0.5, np.array([10.6, 19.7, -5.2]), 0.3
    predict(track, 100.0 + dt)
    update(track, z, sigma)

    F = np.eye(6) + np.eye(6, k=3) * dt
    Q = cv_process_noise(dt, 0.7)
    H = np.hstack([np.eye(3), np.zeros((3, 3))])
    R = np.eye(3) * sigma**2
    x_prior = F @ x0
    P_prior = F @ P0 @ F.T + Q
    S = H @ P_prior @ H.T + R
    K = P_prior @ H.T @ np.linalg.inv(S)
    x_post = x_prior + K @ (z - H @ x_prior)
    P_post = (np.eye(6) - K @ H) @ P_prior
    np.testing.assert_allclose(track.kf.x[:, 0], x_post, rtol=1e-10)
    np.testing.assert_allclose(track.kf.P, P_post, rtol=1e-9, atol=1e-12)
    assert track.stamp_s == 100.5


def test_initiation_uses_a_measured_velocity_only_with_its_sigma():
    cfg = TrackerConfig(init_vel_sigma_m_s=3.0)
    with_sigma = initiate(1, det((0, 0, 0), vel=(1.0, 2.0, 0.0), vel_sigma=0.2), 0.0, cfg)
    np.testing.assert_allclose(with_sigma.kf.x[3:6, 0], [1.0, 2.0, 0.0])
    np.testing.assert_allclose(np.diag(with_sigma.kf.P)[3:], [0.04] * 3)
    without = initiate(2, det((0, 0, 0), vel=(1.0, 2.0, 0.0)), 0.0, cfg)
    np.testing.assert_allclose(without.kf.x[3:6, 0], 0.0)
    np.testing.assert_allclose(np.diag(without.kf.P)[3:], [9.0] * 3)


# ----------------------------------------------------------------------------- gating, association


def test_gate_threshold_is_the_chi_square_quantile():
    assert gate_threshold(0.99, 3) == pytest.approx(11.3449, abs=1e-3)
    for prob in (0.5, 0.9, 0.95, 0.99, 0.999, 0.9999):  # scipy.special's form, as scipy.stats computes it
        for dof in (1, 2, 3, 6):
            assert gate_threshold(prob, dof) == chi2.ppf(prob, dof)
    with pytest.raises(ValueError, match="gate_prob"):
        gate_threshold(1.0)


def test_gnn_finds_the_global_optimum_where_greedy_does_not():
    d2 = np.array([[1.0, 2.0], [2.0, 100.0]])
    gnn = associate(d2, gate=11.34, method="gnn")
    greedy = associate(d2, gate=11.34, method="nearest")
    assert gnn.pairs == ((0, 1), (1, 0))
    assert greedy.pairs == ((0, 0),)
    assert greedy.unassigned_tracks == (1,) and greedy.unassigned_detections == (1,)


def test_association_never_pairs_outside_the_gate():
    d2 = np.array([[50.0, 3.0, np.inf]])
    a = associate(d2, gate=11.34)
    assert a.pairs == ((0, 1),) and a.unassigned_detections == (0, 2)
    empty = associate(np.zeros((0, 2)), gate=11.34)
    assert empty.pairs == () and empty.unassigned_detections == (0, 1)
    with pytest.raises(ValueError, match="association method"):
        associate(d2, 11.34, method="psychic")


def test_far_measurement_is_gated_out_and_starts_a_new_track():
    tracker = ObstacleTracker(TrackerConfig(confirm_hits=2, confirm_window=3))
    for k in range(3):
        tracker.update(k * 0.5, [det((10.0, 0.0, -20.0))])
    (track,) = tracker.tracks()
    report = tracker.update(1.5, [det((10.0, 8.0, -20.0))])  # 8 m off with sigma 0.5: outside
    assert report.associated == 0 and report.initiated == 1
    assert len(tracker) == 2
    old = next(t for t in tracker.tracks(confirmed_only=False) if t.track_id == track.track_id)
    np.testing.assert_allclose(old.pos_m, [10.0, 0.0, -20.0], atol=0.5)


# ----------------------------------------------------------------------------- management


def test_confirmation_needs_m_hits_in_n_scans():
    tracker = ObstacleTracker(TrackerConfig(confirm_hits=3, confirm_window=4))
    hits = [True, False, True, True]
    confirmed_at = None
    for k, hit in enumerate(hits):
        report = tracker.update(k * 0.5, [det((5.0, 5.0, -5.0))] if hit else [])
        if report.confirmed_ids:
            confirmed_at = k
    assert confirmed_at == 3
    assert [t.status for t in tracker.tracks()] == [CONFIRMED]


def test_unconfirmed_track_is_deleted_after_n_scans():
    tracker = ObstacleTracker(TrackerConfig(confirm_hits=3, confirm_window=4))
    tracker.update(0.0, [det((5.0, 5.0, -5.0))])
    reports = [tracker.update(0.5 * k, []) for k in range(1, 4)]
    assert reports[-1].deleted == ((1, "unconfirmed"),)
    assert len(tracker) == 0


def test_confirmed_track_deleted_after_k_consecutive_misses():
    cfg = TrackerConfig(confirm_hits=2, confirm_window=2, delete_misses=3)
    tracker = ObstacleTracker(cfg)
    for k in range(4):
        tracker.update(k * 0.5, [det((5.0, 5.0, -5.0))])
    tracker.update(2.0, [])
    tracker.update(2.5, [])
    tracker.update(3.0, [det((5.0, 5.0, -5.0))])  # a hit resets the miss count
    assert len(tracker) == 1
    deleted = [tracker.update(3.5 + 0.5 * k, []).deleted for k in range(3)]
    assert deleted == [(), (), ((1, "misses"),)]


def test_tracks_out_of_sensor_range_coast_instead_of_missing():
    cfg = TrackerConfig(confirm_hits=2, confirm_window=2, delete_misses=2, max_pos_sigma_m=50.0)
    tracker = ObstacleTracker(cfg)
    for k in range(3):
        tracker.update(k * 0.5, [det((50.0, 0.0, 0.0), radius=5.0)], sensor_pos_m=(40.0, 0.0, 0.0),
                       sensor_range_m=20.0)
    for k in range(3, 10):  # the UAV flew away: 100 m off, range 20 m
        tracker.update(k * 0.5, [], sensor_pos_m=(-50.0, 0.0, 0.0), sensor_range_m=20.0)
    assert len(tracker.tracks()) == 1
    for k in range(10, 12):  # back in view and not detected: two misses delete it
        tracker.update(k * 0.5, [], sensor_pos_m=(40.0, 0.0, 0.0), sensor_range_m=20.0)
    assert len(tracker) == 0


def test_coasting_track_deleted_when_too_uncertain():
    cfg = TrackerConfig(confirm_hits=1, confirm_window=1, max_pos_sigma_m=3.0, accel_psd_m2_s3=1.0,
                        init_vel_sigma_m_s=0.1)
    tracker = ObstacleTracker(cfg)
    tracker.update(0.0, [det((0.0, 0.0, 0.0))])
    far = (1000.0, 0.0, 0.0)
    reasons = [tracker.update(t, [], sensor_pos_m=far, sensor_range_m=1.0).deleted for t in (1.0, 2.0, 60.0)]
    assert reasons == [(), (), ((1, "uncertain"),)]  # variance 0.25 + 0.01 t^2 + t^3/3 passes 9


def test_out_of_order_scans_are_dropped_and_counted():
    tracker = ObstacleTracker()
    tracker.update(5.0, [det((0, 0, 0))])
    assert tracker.update(4.0, [det((0, 0, 0))]) is None
    assert tracker.counters["out_of_order"] == 1 and tracker.last_scan_s == 5.0


def test_track_count_is_bounded_against_floods():
    tracker = ObstacleTracker(TrackerConfig(max_tracks=5))
    report = tracker.update(0.0, [det((100.0 * i, 0, 0)) for i in range(20)])
    assert (report.initiated, report.refused_initiations) == (5, 15) and len(tracker) == 5


def test_ingest_keeps_obstacles_and_averages_radius():
    tracker = ObstacleTracker(TrackerConfig(confirm_hits=2, confirm_window=3, default_radius_m=9.0))
    for k, r in enumerate((4.0, 6.0, None)):
        tracker.ingest(RadarMessage(k * 0.5, 0, (det((0, 0, -10), radius=r), det((80, 0, -10), kind="target"))))
    (track,) = tracker.tracks()
    assert track.radius_m == pytest.approx(5.0)
    assert len(tracker) == 1


def test_predict_to_extrapolates_without_changing_tracks():
    tracker = ObstacleTracker(TrackerConfig(confirm_hits=2, confirm_window=2))
    for k in range(10):
        t = k * 0.5
        tracker.update(t, [det((2.0 * t, 0.0, -10.0), sigma=0.05)])
    now = tracker.tracks()[0]
    ahead = tracker.predict_to(4.5 + 2.0)[0]
    np.testing.assert_allclose(ahead.pos_m, now.pos_m + 2.0 * now.vel_m_s)
    np.testing.assert_allclose(now.vel_m_s, [2.0, 0.0, 0.0], atol=0.1)
    assert np.trace(ahead.pos_cov_m2) > np.trace(now.pos_cov_m2)
    np.testing.assert_array_equal(tracker.tracks()[0].pos_m, now.pos_m)
    assert tracker.predict_to(0.0)[0].stamp_s == now.stamp_s  # the past gives the current state


def test_config_rejects_bad_values_by_name():
    for kwargs, name in [({"gate_prob": 1.5}, "gate_prob"), ({"confirm_hits": 5}, "confirm_hits"),
                         ({"accel_psd_m2_s3": 0.0}, "accel_psd_m2_s3"),
                         ({"max_pos_sigma_m": float("nan")}, "max_pos_sigma_m"),
                         ({"association": "x"}, "association")]:
        with pytest.raises(ValueError, match=name):
            TrackerConfig(**kwargs)


# ----------------------------------------------------------------------------- accuracy, consistency


def test_moving_obstacles_with_missed_detections_are_tracked_below_noise():
    """Two obstacles crossing the radar at 2-3 m/s, 20% of detections missed: confirmed
    tracks keep their ids and their RMSE stays under the 0.5 m measurement sigma."""
    rng = np.random.default_rng(7)
    sigma, dt = 0.5, 0.5
    tracker = ObstacleTracker(TrackerConfig(accel_psd_m2_s3=0.05))
    starts = np.array([[0.0, 0.0, -20.0], [0.0, 30.0, -25.0]])
    vels = np.array([[2.0, 0.5, 0.0], [0.0, -3.0, 0.2]])
    errors, ids = [], {0: set(), 1: set()}
    for k in range(80):
        t = k * dt
        truth = starts + vels * t
        dets = [det(p + rng.normal(0, sigma, 3), sigma) for p in truth if rng.random() < 0.8]
        tracker.update(t, dets)
        for est in tracker.tracks():
            j = int(np.argmin(np.linalg.norm(truth - est.pos_m, axis=1)))
            ids[j].add(est.track_id)
            if k >= 10:
                errors.append(np.sum((est.pos_m - truth[j]) ** 2))
    rmse_per_axis = float(np.sqrt(np.mean(errors) / 3))
    assert rmse_per_axis < sigma, rmse_per_axis
    assert len(errors) > 2 * 60
    assert len(ids[0]) == 1 and len(ids[1]) == 1 and ids[0] != ids[1]


def test_filter_nees_and_nis_are_consistent_over_50_seeded_runs():
    """Truth drawn from the same white-noise-acceleration model, irregular scan times: the
    per-scan mean NEES over 50 runs lies in the 95% chi-square(6) band at >= 90% of scans, and
    the mean NIS in the chi-square(3) band."""
    n_runs, n_steps, q, sigma = 50, 40, 0.5, 0.5
    cfg = TrackerConfig(model="cv", accel_psd_m2_s3=q, init_vel_sigma_m_s=2.0)
    nees = np.zeros((n_runs, n_steps))
    nis = np.zeros((n_runs, n_steps))
    for run in range(n_runs):
        rng = np.random.default_rng(1000 + run)
        z0 = rng.normal(0, 50, 3)
        track = initiate(1, det(z0, sigma), 0.0, cfg)
        x = np.concatenate([z0 + rng.normal(0, sigma, 3), rng.normal(0, 2.0, 3)])  # truth ~ prior
        t = 0.0
        for k in range(n_steps):
            dt = float(rng.uniform(0.1, 1.0))
            t += dt
            x = cv_transition(dt) @ x + rng.multivariate_normal(np.zeros(6), cv_process_noise(dt, q))
            z = x[:3] + rng.normal(0, sigma, 3)
            predict(track, t)
            y = z - track.kf.x[:3, 0]
            nis[run, k] = y @ np.linalg.solve(track.kf.P[:3, :3] + np.eye(3) * sigma**2, y)
            update(track, z, sigma)
            e = x - track.kf.x[:, 0]
            nees[run, k] = e @ np.linalg.solve(track.kf.P, e)
    lo, hi = chi2.ppf([0.025, 0.975], 6 * n_runs) / n_runs
    per_scan = nees.mean(axis=0)
    assert np.mean((per_scan >= lo) & (per_scan <= hi)) >= 0.9, per_scan
    assert lo <= per_scan.mean() <= hi
    lo3, hi3 = chi2.ppf([0.025, 0.975], 3 * n_runs * n_steps) / (n_runs * n_steps)
    assert lo3 <= nis.mean() <= hi3, nis.mean()


def test_nees_check_detects_an_overconfident_filter():
    """The NEES check can fail: a filter told q 100x too small on a manoeuvring truth is
    overconfident and its mean NEES leaves the band (so the test above is not vacuous)."""
    q_true, q_filter, sigma, n_runs = 2.0, 0.02, 0.5, 20
    cfg = TrackerConfig(model="cv", accel_psd_m2_s3=q_filter, init_vel_sigma_m_s=2.0)
    nees = []
    for run in range(n_runs):
        rng = np.random.default_rng(run)
        track = initiate(1, det((0, 0, 0), sigma), 0.0, cfg)
        x = np.concatenate([rng.normal(0, sigma, 3), rng.normal(0, 2.0, 3)])
        for k in range(1, 41):
            x = cv_transition(0.5) @ x + rng.multivariate_normal(np.zeros(6), cv_process_noise(0.5, q_true))
            predict(track, 0.5 * k)
            update(track, x[:3] + rng.normal(0, sigma, 3), sigma)
            e = x - track.kf.x[:, 0]
            nees.append(e @ np.linalg.solve(track.kf.P, e))
    assert np.mean(nees) > chi2.ppf(0.975, 6 * n_runs) / n_runs


def test_tentative_status_is_reported_for_unconfirmed_tracks():
    tracker = ObstacleTracker()
    tracker.update(0.0, [det((0, 0, 0))])
    assert tracker.tracks() == []
    assert [t.status for t in tracker.tracks(confirmed_only=False)] == [TENTATIVE]


def test_tracking_bench_reports_rmse_and_nees_for_the_paper_obstacle():
    from sitl_bridge.tools.bench.tracking_bench import tracking_bench

    report = tracking_bench("paper", n_runs=4, seed=3, n_scans=40)
    moving, matched = report["moving_obstacle"], report["model_matched"]
    assert moving["motion"] == "patrol" and moving["runs_with_confirmed_track"] == 4
    assert moving["sigma_m"] == pytest.approx(0.5) and moving["vel_sigma_m_s"] == pytest.approx(0.4)
    assert report["moving_obstacle_position_only"]["vel_sigma_m_s"] is None
    assert moving["rmse_per_axis_m"] < moving["sigma_m"]
    assert moving["rmse_3d_m"] == pytest.approx(moving["rmse_per_axis_m"] * np.sqrt(3), rel=0.3)
    assert 0.0 < matched["nees_mean"] < 20.0
    lo, hi = matched["nees_band_95"]
    assert lo < 6.0 < hi
    lo3, hi3 = matched["pos_nees_band_95"]
    assert lo3 < 3.0 < hi3 and 0.0 < matched["pos_nees_mean"] < 10.0
    assert tracking_bench("paper", n_runs=4, seed=3, n_scans=40) == report  # seeded: repeats exactly
