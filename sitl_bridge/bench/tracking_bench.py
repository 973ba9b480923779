"""Tracking figures of issue 4: RMSE and NEES of the obstacle tracker over seeded runs.

Two cases, each over ``n_runs`` seeded runs (run i uses ``numpy.random.default_rng([seed, i])``):

``moving_obstacle``: the scenario's first moving obstacle (patrol or bounce, in local NED
metres), seen by a radar that keeps it in view, scanned every ``step_s`` with +-10% timing
jitter, detected with the scenario's probability and Gaussian position noise of the
scenario's sigma. Reported: per-axis and 3D position RMSE of the confirmed track against the
truth (all scans after confirmation), mean NEES (6 dof) of the confirmed track, the 95%
chi-square band of a per-scan mean over ``n_runs`` runs and the fraction of scans whose mean
lies inside it. The truth turns round at the patrol ends, which a constant-velocity model
does not know: this is the honest case.

``model_matched``: truth drawn from the tracker's own white-noise-acceleration model (same
q, irregular scan times), through the whole tracker: the NEES there checks the filter and
the track management together.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy.stats import chi2

from sim.geo import world_to_ned_m
from sim.scenario import ObstacleSpec, Scenario, load_scenario
from sitl_bridge.messages import RadarDetection
from sitl_bridge.tracking import ObstacleTracker, TrackerConfig, cv_process_noise, cv_transition
from sitl_bridge.tracking.config import tracker_config_for


def _patrol_truth(spec: ObstacleSpec, times_s: np.ndarray, mpu: float, step_s: float
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Position (T,3) and velocity (T,3) in NED of a patrol from ``position`` toward the
    second waypoint, back and forth between the two, at ``speed`` (as sim.motion does)."""
    a = world_to_ned_m(spec.waypoints[0], mpu)
    b = world_to_ned_m(spec.waypoints[1], mpu)
    start = world_to_ned_m(spec.position, mpu)
    leg_m = float(np.linalg.norm(b - a))
    speed_m_s = spec.speed * mpu / step_s
    unit = (b - a) / leg_m
    s0 = float(np.clip((start - a) @ unit, 0.0, leg_m))
    phase = (s0 + speed_m_s * times_s) % (2 * leg_m)
    outbound = phase <= leg_m
    s = np.where(outbound, phase, 2 * leg_m - phase)
    pos = a + s[:, None] * unit
    vel = np.where(outbound, 1.0, -1.0)[:, None] * unit * speed_m_s
    return pos, vel


def _bounce_truth(spec: ObstacleSpec, times_s: np.ndarray, mpu: float, step_s: float
                  ) -> tuple[np.ndarray, np.ndarray]:
    """A straight run at the obstacle's velocity (a bounce between walls is a patrol's
    turn-round; the straight part is what this gives)."""
    start = world_to_ned_m(spec.position, mpu)
    vel = world_to_ned_m(spec.velocity, mpu) / step_s
    return start + times_s[:, None] * vel, np.broadcast_to(vel, (len(times_s), 3)).copy()


def _moving_spec(scenario: Scenario) -> ObstacleSpec:
    for spec in scenario.obstacles:
        if spec.motion in ("patrol", "bounce"):
            return spec
    return ObstacleSpec(position=(1.0, 1.0, 1.0), radius=0.5, motion="bounce", velocity=(0.1, 0.05, 0.0))


def _scan_times(rng: np.random.Generator, n: int, step_s: float) -> np.ndarray:
    return np.arange(n) * step_s + rng.uniform(-0.1, 0.1, n) * step_s


def _run_one(tracker: ObstacleTracker, times_s: np.ndarray, pos: np.ndarray, vel: np.ndarray,
             sigma_m: float, p_detect: float, radius_m: float, rng: np.random.Generator
             ) -> tuple[list[np.ndarray], list[float], list[int], set[int]]:
    """Feed one run; return per-scan position errors, NEES and scan indices of the confirmed
    track nearest the truth (scans without a confirmed track are skipped), and the ids of
    the tracks that were nearest (one id: the obstacle was never lost)."""
    errors, nees, scans, ids = [], [], [], set()
    for k, t in enumerate(times_s):
        seen = rng.random() < p_detect
        dets = [RadarDetection("obstacle", tuple(pos[k] + rng.normal(0.0, sigma_m, 3)), sigma_m,
                               radius_m=radius_m)] if seen else []
        tracker.update(float(t), dets)
        confirmed = tracker.tracks()
        if not confirmed:
            continue
        best = min(confirmed, key=lambda e: float(np.linalg.norm(e.pos_m - pos[k])))
        track = next(tr for tr in tracker._tracks if tr.track_id == best.track_id)
        e = np.concatenate([pos[k], vel[k]]) - track.kf.x[:, 0]
        errors.append(e[:3])
        nees.append(float(e @ np.linalg.solve(track.kf.P, e)))
        scans.append(k)
        ids.add(best.track_id)
    return errors, nees, scans, ids


def _summary(errors: list[np.ndarray], nees_by_scan: dict[int, list[float]], n_runs: int,
             sigma_m: float, runs_confirmed: int, track_ids: int) -> dict[str, Any]:
    err = np.array(errors).reshape(-1, 3)
    nees_all = [v for vs in nees_by_scan.values() for v in vs]
    lo, hi = (float(b) for b in chi2.ppf([0.025, 0.975], 6 * n_runs) / n_runs)
    full = [np.mean(vs) for vs in nees_by_scan.values() if len(vs) == n_runs]
    inside = [lo <= m <= hi for m in full]
    return {
        "sigma_m": sigma_m,
        "rmse_per_axis_m": float(np.sqrt(np.mean(err**2))) if err.size else math.nan,
        "rmse_3d_m": float(np.sqrt(np.mean(np.sum(err**2, axis=1)))) if err.size else math.nan,
        "rmse_below_sigma": bool(err.size and np.sqrt(np.mean(err**2)) < sigma_m),
        "nees_mean": float(np.mean(nees_all)) if nees_all else math.nan,
        "nees_band_95": [lo, hi],
        "nees_mean_in_band": bool(nees_all and lo <= float(np.mean(full)) <= hi) if full else False,
        "nees_fraction_of_scans_in_band": float(np.mean(inside)) if inside else math.nan,
        "scans_scored": len(err),
        "runs_with_confirmed_track": runs_confirmed,
        "track_breaks_per_run": (track_ids - runs_confirmed) / n_runs,
    }


def _moving_obstacle_case(scenario: Scenario, n_runs: int, seed: int, config: TrackerConfig,
                          n_scans: int) -> dict[str, Any]:
    mpu, step_s = scenario.space.meters_per_unit, scenario.space.step_s
    spec = _moving_spec(scenario)
    truth = _patrol_truth if spec.motion == "patrol" else _bounce_truth
    sigma_m = scenario.sensing.position_noise_sigma * mpu
    errors: list[np.ndarray] = []
    nees_by_scan: dict[int, list[float]] = {}
    runs_confirmed = track_ids = 0
    for run in range(n_runs):
        rng = np.random.default_rng([seed, run])
        times = _scan_times(rng, n_scans, step_s)
        pos, vel = truth(spec, times, mpu, step_s)
        e, nees, scans, ids = _run_one(ObstacleTracker(config), times, pos, vel, sigma_m,
                                  scenario.sensing.obstacle_detection_prob, spec.radius * mpu, rng)
        errors += e
        runs_confirmed += bool(scans)
        track_ids += len(ids)
        for k, v in zip(scans, nees, strict=True):
            nees_by_scan.setdefault(k, []).append(v)
    out = _summary(errors, nees_by_scan, n_runs, sigma_m, runs_confirmed, track_ids)
    out.update(motion=spec.motion, speed_m_s=float(np.linalg.norm(vel[0])), scan_period_s=step_s)
    return out


def _model_matched_case(scenario: Scenario, n_runs: int, seed: int, config: TrackerConfig,
                        n_scans: int) -> dict[str, Any]:
    step_s = scenario.space.step_s
    sigma_m = scenario.sensing.position_noise_sigma * scenario.space.meters_per_unit
    q = config.accel_psd_m2_s3
    errors: list[np.ndarray] = []
    nees_by_scan: dict[int, list[float]] = {}
    runs_confirmed = track_ids = 0
    for run in range(n_runs):
        rng = np.random.default_rng([seed, 10_000 + run])
        times = np.cumsum(rng.uniform(0.5, 1.5, n_scans) * step_s)
        x = np.concatenate([rng.normal(0.0, 20.0, 3), rng.normal(0.0, config.init_vel_sigma_m_s, 3)])
        states = []
        for k in range(n_scans):
            dt = times[k] - (times[k - 1] if k else 0.0)
            x = cv_transition(dt) @ x + rng.multivariate_normal(np.zeros(6), cv_process_noise(dt, q))
            states.append(x)
        states_arr = np.array(states)
        e, nees, scans, ids = _run_one(ObstacleTracker(config), times, states_arr[:, :3], states_arr[:, 3:],
                                  sigma_m, 1.0, 1.0, rng)
        errors += e
        runs_confirmed += bool(scans)
        track_ids += len(ids)
        for k, v in zip(scans, nees, strict=True):
            nees_by_scan.setdefault(k, []).append(v)
    return _summary(errors, nees_by_scan, n_runs, sigma_m, runs_confirmed, track_ids)


def tracking_bench(scenario: str | Scenario = "paper", n_runs: int = 50, seed: int = 0,
                   n_scans: int | None = None, **config_overrides: Any) -> dict[str, Any]:
    """RMSE and NEES of the tracker on ``scenario`` over ``n_runs`` seeded runs of
    ``n_scans`` scans (default: the scenario's ``max_steps``). Returns a JSON-ready dict."""
    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    config = tracker_config_for(sc, **config_overrides)
    scans = n_scans or sc.episode.max_steps
    return {
        "scenario": sc.name, "n_runs": n_runs, "seed": seed, "n_scans": scans,
        "config": {k: getattr(config, k) for k in config.__dataclass_fields__},
        "moving_obstacle": _moving_obstacle_case(sc, n_runs, seed, config, scans),
        "model_matched": _model_matched_case(sc, n_runs, seed, config, scans),
    }
