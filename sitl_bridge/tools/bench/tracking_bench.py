"""``swarmsearch bench tracking``: the tracking figures of issue 4, RMSE and NEES of the
obstacle tracker over seeded runs, and its cost per scan.

Cases, each over ``n_runs`` seeded runs (run i uses ``numpy.random.default_rng([seed, i])``,
the model-matched case ``[seed, 10_000 + i]``), ``n_scans`` scans each:

``moving_obstacle``: the scenario's first moving obstacle (patrol or bounce, in local NED
metres), seen by a radar that keeps it in view, scanned every ``step_s`` with +-10% timing
jitter, detected with the scenario's probability, with Gaussian position noise of the
scenario's sigma and, as the simulated radar (:mod:`sitl_bridge.sitl.radar`) publishes
it, a measured velocity with the scenario's velocity sigma. The patrol turns round instantly
at its waypoints, which no constant-velocity model knows: this is the honest case.
``moving_obstacle_position_only``: the same without the velocity measurement (a radar that
reports positions only).
``model_matched``: truth drawn from the tracker's own model (for the IMM: white-noise
acceleration switching between its PSDs as its Markov chain says), irregular scan times,
through the whole tracker: the NEES there checks the filter and track management together.

Definitions (per case). Scored scans: every scan of every run at which a confirmed track
exists, using the confirmed track nearest the truth, after the scan's update. Error e = truth
- estimate. ``rmse_per_axis_m`` = sqrt(mean over scored scans and the 3 axes of e_axis^2),
comparable with the per-axis radar sigma; ``rmse_3d_m`` = sqrt(mean |e_pos|^2) (= sqrt(3) x
per axis for isotropic errors). ``nees``: e' P^-1 e of the full state (6 dof) with the track's
combined covariance; ``pos_nees``: the position part only (3 dof, with P's position block).
``*_mean``: over all scored scans and runs. ``*_band_95``: the 95% two-sided chi-square band
of a per-scan mean over the n_runs runs, chi2.ppf([0.025, 0.975], dof * n_runs) / n_runs;
``*_mean_in_band``: the overall mean inside that band; ``*_fraction_of_scans_in_band``: the
fraction of scan indices (those scored in all runs) whose mean over the runs lies inside it
(about 0.95 for a consistent filter). ``*_after_turn`` / ``*_straight``: the same means over
scans up to 2 s after a truth velocity change, and over the others. ``maneuver_prob_*``: mean
IMM probability of the highest-noise model there. ``track_breaks_per_run``: extra track ids
that were nearest the truth, per run (0: the obstacle was never lost).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from sim.scenario import Scenario, load_scenario
from sitl_bridge.bus.messages import RadarDetection

if TYPE_CHECKING:  # the tracker (filterpy, scipy) loads when a benchmark runs, not when the CLI parser is built
    from sitl_bridge.tracking import ObstacleTracker, TrackerConfig, TrackEstimate

HELP = "obstacle tracker RMSE / NEES over seeded runs and its cost per scan (issue 4)"
DESCRIPTION = """Feed the obstacle tracker seeded radar scans of a scenario's moving obstacle and of
a truth drawn from its own model; report position RMSE (per axis and 3D) against the radar sigma,
NEES (6 dof state, 3 dof position) against the 95% chi-square band of a mean over the runs, track
breaks, and the cost of one scan with 3 tracks (update + predict_to, wall clock).

examples:
  swarmsearch bench tracking --json
  swarmsearch bench tracking --model cv --runs 50"""


@dataclass
class _Scores:
    """Per-scan records of one case: errors (3,), NEES, manoeuvre probability, by scan index."""

    errors: list[np.ndarray] = field(default_factory=list)
    nees: dict[int, list[float]] = field(default_factory=dict)
    pos_nees: dict[int, list[float]] = field(default_factory=dict)
    turn: list[bool] = field(default_factory=list)
    flat_nees: list[float] = field(default_factory=list)
    flat_pos_nees: list[float] = field(default_factory=list)
    maneuver_prob: list[float] = field(default_factory=list)
    runs_confirmed: int = 0
    track_ids: int = 0

    def add(self, k: int, est: TrackEstimate, truth: np.ndarray, near_turn: bool) -> None:
        assert est.state_cov is not None
        e = truth - np.concatenate([est.pos_m, est.vel_m_s])
        n6 = float(e @ np.linalg.solve(est.state_cov, e))
        n3 = float(e[:3] @ np.linalg.solve(est.state_cov[:3, :3], e[:3]))
        self.errors.append(e[:3])
        self.nees.setdefault(k, []).append(n6)
        self.pos_nees.setdefault(k, []).append(n3)
        self.flat_nees.append(n6)
        self.flat_pos_nees.append(n3)
        self.turn.append(near_turn)
        self.maneuver_prob.append(est.mode_probs[-1] if len(est.mode_probs) > 1 else 0.0)


def _run_one(tracker: ObstacleTracker, times_s: np.ndarray, pos: np.ndarray, vel: np.ndarray,
             sigma_m: float, vel_sigma_m_s: float | None, p_detect: float, radius_m: float,
             rng: np.random.Generator, scores: _Scores, near_turn: np.ndarray) -> None:
    """Feed one run and score the confirmed track nearest the truth at every scan;
    ``near_turn`` (T,) bool marks the scans scored as after a turn-round."""
    ids: set[int] = set()
    for k, t in enumerate(times_s):
        seen = rng.random() < p_detect
        dets = []
        if seen:
            z = tuple(pos[k] + rng.normal(0.0, sigma_m, 3))
            v = None if vel_sigma_m_s is None else tuple(vel[k] + rng.normal(0.0, vel_sigma_m_s, 3))
            dets = [RadarDetection("obstacle", z, sigma_m, v, vel_sigma_m_s, radius_m=radius_m)]
        tracker.update(float(t), dets)
        confirmed = tracker.tracks()
        if not confirmed:
            continue
        best = min(confirmed, key=lambda e: float(np.linalg.norm(e.pos_m - pos[k])))
        scores.add(k, best, np.concatenate([pos[k], vel[k]]), bool(near_turn[k]))
        ids.add(best.track_id)
    scores.runs_confirmed += bool(ids)
    scores.track_ids += len(ids)


def _nees_summary(prefix: str, by_scan: dict[int, list[float]], flat: np.ndarray, turn: np.ndarray,
                  dof: int, n_runs: int) -> dict[str, Any]:
    from scipy.stats import chi2

    lo, hi = (float(b) for b in chi2.ppf([0.025, 0.975], dof * n_runs) / n_runs)
    full = [float(np.mean(vs)) for vs in by_scan.values() if len(vs) == n_runs]
    mean = float(np.mean(flat)) if flat.size else math.nan
    return {
        f"{prefix}_mean": mean,
        f"{prefix}_band_95": [lo, hi],
        f"{prefix}_mean_in_band": bool(flat.size and lo <= mean <= hi),
        f"{prefix}_fraction_of_scans_in_band": float(np.mean([lo <= m <= hi for m in full])) if full else math.nan,
        f"{prefix}_mean_straight": float(np.mean(flat[~turn])) if (~turn).any() else math.nan,
        f"{prefix}_mean_after_turn": float(np.mean(flat[turn])) if turn.any() else math.nan,
    }


def _summary(s: _Scores, n_runs: int, sigma_m: float, vel_sigma_m_s: float | None) -> dict[str, Any]:
    err = np.array(s.errors).reshape(-1, 3)
    turn = np.array(s.turn, dtype=bool)
    per_axis = float(np.sqrt(np.mean(err**2))) if err.size else math.nan
    rmse_3d = float(np.sqrt(np.mean(np.sum(err**2, axis=1)))) if err.size else math.nan
    prob = np.array(s.maneuver_prob)
    out: dict[str, Any] = {
        "sigma_m": sigma_m, "vel_sigma_m_s": vel_sigma_m_s,
        "rmse_per_axis_m": per_axis, "rmse_3d_m": rmse_3d,
        "rmse_below_sigma": bool(err.size and per_axis < sigma_m),
        "rmse_3d_below_sigma": bool(err.size and rmse_3d < sigma_m),
    }
    out.update(_nees_summary("nees", s.nees, np.array(s.flat_nees), turn, 6, n_runs))
    out.update(_nees_summary("pos_nees", s.pos_nees, np.array(s.flat_pos_nees), turn, 3, n_runs))
    out.update({
        "maneuver_prob_straight": float(np.mean(prob[~turn])) if (~turn).any() else math.nan,
        "maneuver_prob_after_turn": float(np.mean(prob[turn])) if turn.any() else math.nan,
        "scans_scored": len(err), "scans_after_turn": int(turn.sum()),
        "runs_with_confirmed_track": s.runs_confirmed,
        "track_breaks_per_run": (s.track_ids - s.runs_confirmed) / n_runs,
    })
    return out


def _vel_sigma(scenario: Scenario) -> float | None:
    """The velocity sigma the simulated radar reports (m/s), None if it measures none."""
    sigma = scenario.sensing.velocity_noise_sigma * scenario.space.meters_per_unit / scenario.space.step_s
    return max(sigma, 0.01) if scenario.sensing.velocity_noise_sigma > 0 else None


def _moving_obstacle_case(scenario: Scenario, n_runs: int, seed: int, config: TrackerConfig,
                          n_scans: int, with_velocity: bool) -> dict[str, Any]:
    from sitl_bridge.tools.bench.tracking_truth import after_turn, bounce_truth, moving_spec, patrol_truth
    from sitl_bridge.tracking import ObstacleTracker

    mpu, step_s = scenario.space.meters_per_unit, scenario.space.step_s
    spec = moving_spec(scenario)
    truth = patrol_truth if spec.motion == "patrol" else bounce_truth
    sigma_m = scenario.sensing.position_noise_sigma * mpu
    vel_sigma = _vel_sigma(scenario) if with_velocity else None
    scores = _Scores()
    vel = np.zeros((1, 3))
    for run in range(n_runs):
        rng = np.random.default_rng([seed, run])
        times = np.arange(n_scans) * step_s + rng.uniform(-0.1, 0.1, n_scans) * step_s
        pos, vel = truth(spec, times, mpu, step_s)
        _run_one(ObstacleTracker(config), times, pos, vel, sigma_m, vel_sigma,
                 scenario.sensing.obstacle_detection_prob, spec.radius * mpu, rng, scores, after_turn(times, vel))
    out = _summary(scores, n_runs, sigma_m, vel_sigma)
    out.update(motion=spec.motion, speed_m_s=float(np.linalg.norm(vel[0])), scan_period_s=step_s)
    return out


def _model_matched_case(scenario: Scenario, n_runs: int, seed: int, config: TrackerConfig,
                        n_scans: int) -> dict[str, Any]:
    from sitl_bridge.tools.bench.tracking_truth import switching_truth
    from sitl_bridge.tracking import ObstacleTracker

    step_s = scenario.space.step_s
    sigma_m = scenario.sensing.position_noise_sigma * scenario.space.meters_per_unit
    scores = _Scores()
    for run in range(n_runs):
        rng = np.random.default_rng([seed, 10_000 + run])
        times = np.cumsum(rng.uniform(0.5, 1.5, n_scans) * step_s)
        x0 = np.concatenate([rng.normal(0.0, 20.0, 3), rng.normal(0.0, config.init_vel_sigma_m_s, 3)])
        states, _modes = switching_truth(config, times, x0, rng)
        _run_one(ObstacleTracker(config), times, states[:, :3], states[:, 3:], sigma_m, None, 1.0, 1.0, rng, scores,
                 np.zeros(n_scans, dtype=bool))
    return _summary(scores, n_runs, sigma_m, None)


def tracking_bench(scenario: str | Scenario = "paper", n_runs: int = 50, seed: int = 0,
                   n_scans: int | None = None, **config_overrides: Any) -> dict[str, Any]:
    """RMSE and NEES of the tracker on ``scenario`` over ``n_runs`` seeded runs of
    ``n_scans`` scans (default: the scenario's ``max_steps``). Returns a JSON-ready dict
    (keys in the module docstring); seeded, so it repeats exactly."""
    from sitl_bridge.tracking.config import tracker_config_for

    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    config = tracker_config_for(sc, **config_overrides)
    scans = n_scans or sc.episode.max_steps
    return {
        "scenario": sc.name, "n_runs": n_runs, "seed": seed, "n_scans": scans,
        "config": {k: getattr(config, k) for k in config.__dataclass_fields__},
        "moving_obstacle": _moving_obstacle_case(sc, n_runs, seed, config, scans, with_velocity=True),
        "moving_obstacle_position_only": _moving_obstacle_case(sc, n_runs, seed, config, scans,
                                                               with_velocity=False),
        "model_matched": _model_matched_case(sc, n_runs, seed, config, scans),
    }


def tracking_scan_cost(scenario: str | Scenario = "paper", n_scans: int = 2000, seed: int = 0,
                       **config_overrides: Any) -> dict[str, Any]:
    """Wall-clock cost of one scan with 3 confirmed tracks, as the agent pays it per radar
    message: ``update`` (predict, gate, associate, update, manage) plus ``predict_to`` of
    every confirmed track. Three obstacles: the scenario's moving one and two straight runs
    20 m and 40 m off it, with the radar's position and velocity noise. Milliseconds."""
    from sitl_bridge.tools.bench.tracking_truth import bounce_truth, moving_spec, patrol_truth
    from sitl_bridge.tracking import ObstacleTracker
    from sitl_bridge.tracking.config import tracker_config_for

    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    config = tracker_config_for(sc, **config_overrides)
    mpu, step_s = sc.space.meters_per_unit, sc.space.step_s
    spec = moving_spec(sc)
    rng = np.random.default_rng([seed, 20_000])
    times = np.arange(n_scans) * step_s
    truth = patrol_truth if spec.motion == "patrol" else bounce_truth
    pos0, vel0 = truth(spec, times, mpu, step_s)
    offsets = [np.zeros(3), np.array([20.0, 0.0, 0.0]), np.array([40.0, 0.0, -5.0])]
    drift = [np.zeros(3), np.array([0.0, 1.0, 0.0]), np.array([0.0, -1.2, 0.0])]
    sigma_m, vel_sigma = sc.sensing.position_noise_sigma * mpu, _vel_sigma(sc)
    tracker = ObstacleTracker(config)
    cost_ms, tracks = [], []
    for k, t in enumerate(times):
        dets = []
        for off, dv in zip(offsets, drift, strict=True):
            p = pos0[k] + off + dv * t
            v = None if vel_sigma is None else tuple(vel0[k] + dv + rng.normal(0.0, vel_sigma, 3))
            dets.append(RadarDetection("obstacle", tuple(p + rng.normal(0.0, sigma_m, 3)), sigma_m, v, vel_sigma))
        start = time.perf_counter()
        tracker.update(float(t), dets)
        tracker.predict_to(float(t) + 0.05)
        cost_ms.append((time.perf_counter() - start) * 1e3)
        tracks.append(len(tracker.tracks()))
    cost = np.array(cost_ms[10:])  # the first scans initiate tracks
    return {"model": config.model, "n_scans": len(cost), "tracks_mean": float(np.mean(tracks[10:])),
            "p50_ms": float(np.percentile(cost, 50)), "p99_ms": float(np.percentile(cost, 99)),
            "max_ms": float(np.max(cost))}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", default="paper", help="shipped scenario name or TOML path (default paper)")
    parser.add_argument("--runs", type=int, default=50, help="seeded runs per case (default 50)")
    parser.add_argument("--seed", type=int, default=0, help="base seed (default 0)")
    parser.add_argument("--scans", type=int, default=None, help="scans per run (default: the scenario's max_steps)")
    parser.add_argument("--model", choices=("imm", "cv"), default="imm", help="tracker motion model (default imm)")
    parser.add_argument("--cost-scans", type=int, default=2000,
                        help="scans timed for the per-scan cost with 3 tracks (0: skip; default 2000)")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a summary")


def run(args: argparse.Namespace) -> int:
    if args.runs < 1 or (args.scans is not None and args.scans < 1) or args.cost_scans < 0:
        raise ValueError("--runs and --scans must be >= 1 and --cost-scans >= 0")
    result = tracking_bench(args.scenario, args.runs, args.seed, args.scans, model=args.model)
    if args.cost_scans:
        result["scan_cost"] = tracking_scan_cost(args.scenario, args.cost_scans, args.seed, model=args.model)
    if args.json:
        print(json.dumps(result))  # noqa: T201
        return 0
    for case in ("moving_obstacle", "moving_obstacle_position_only", "model_matched"):
        r = result[case]
        print(f"{case}: RMSE per axis {r['rmse_per_axis_m']:.3f} m, 3D {r['rmse_3d_m']:.3f} m "  # noqa: T201
              f"(sigma {r['sigma_m']:.3f} m); NEES {r['nees_mean']:.2f} in [{r['nees_band_95'][0]:.2f}, "
              f"{r['nees_band_95'][1]:.2f}] {r['nees_mean_in_band']}, position NEES {r['pos_nees_mean']:.2f} in "
              f"[{r['pos_nees_band_95'][0]:.2f}, {r['pos_nees_band_95'][1]:.2f}] {r['pos_nees_mean_in_band']}; "
              f"breaks/run {r['track_breaks_per_run']:.2f}")
    if "scan_cost" in result:
        c = result["scan_cost"]
        print(f"scan cost ({c['tracks_mean']:.1f} tracks): p50 {c['p50_ms']:.3f} ms, "  # noqa: T201
              f"p99 {c['p99_ms']:.3f} ms")
    return 0
