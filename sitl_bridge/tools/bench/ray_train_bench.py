"""``swarmsearch bench ray-train``: one training run in a single process beside the very same run
(seed, scenario, hyper-parameters, UAV-step budget) on Ray rollout workers (issue 16).

Both runs go through :func:`policy.train.api.train`, into ``OUT/local`` and ``OUT/ray``. Reported
per run: wall clock of training, UAV-steps per second, the greedy evaluation of its artifact; for
the Ray run also its time split (:meth:`policy.train.ray_rollout.RayPPOTrainer.figures`: the
learner's wait for the rollouts, the slowest worker's own rollout, the updates, and Ray's overhead
on the critical path: the wait beyond the slowest rollout, the snapshot and the join) and its
speed against the single process. ``OUT/learning_curve.png`` overlays the two runs' training
success (sampled actions, a running mean over 5 iterations) against UAV-steps; ``OUT/bench.json``
holds the figures.

The two runs do not see the same worlds (the Ray workers' worlds are seeded per worker), so their
curves agree in trend, not point by point.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import platform
import time
from pathlib import Path
from typing import Any

HELP = "training on Ray rollout workers beside one process: UAV-steps/s, Ray's overhead, curves (issue 16)"
DESCRIPTION = """Train the same run (seed, scenario, UAV-step budget) in one process and on Ray rollout workers,
then print the throughput of each, the Ray run's time split and overhead, and write
OUT/learning_curve.png (training success against UAV-steps, both runs) and OUT/bench.json.

examples:
  swarmsearch bench ray-train --scenario large --workers 2 --uav-steps 3000000
  swarmsearch bench ray-train --scenario large --ray 10.0.0.1:6379 --workers 16 --n-envs 256 --json"""

log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", default="large", help="shipped scenario name or .toml path (default large)")
    parser.add_argument("--workers", type=int, default=2, help="Ray rollout workers (default 2)")
    parser.add_argument("--ray", default="local", metavar="ADDRESS",
                        help="the Ray cluster: local (default: an instance on this machine), HOST:PORT or auto")
    parser.add_argument("--seed", type=int, default=0, help="training seed of both runs (default 0)")
    parser.add_argument("--uav-steps", type=int, default=3_000_000, help="UAV-step budget of each run (default 3 M)")
    parser.add_argument("--n-envs", type=int, default=64, help="worlds per iteration, split over the workers (64)")
    parser.add_argument("--device", default="cpu", help="the learner's device in both runs (default cpu)")
    parser.add_argument("--threads", type=int, default=1, help="the learner's torch threads (default 1)")
    parser.add_argument("--eval-episodes", type=int, default=200, help="greedy evaluation episodes (default 200)")
    parser.add_argument("--skip-local", action="store_true", help="only the Ray run (a cluster's scaling series)")
    parser.add_argument("--out", default=None, help="folder for the runs (default runs/bench-ray-train-<time>)")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")


def _config(args: argparse.Namespace, run_dir: Path, ray: str | None) -> Any:
    from policy.train.config import TrainConfig

    return TrainConfig(scenario=args.scenario, out=run_dir, seed=args.seed, uav_steps=args.uav_steps,
                       n_envs=args.n_envs, device=args.device, threads=args.threads,
                       eval_episodes=args.eval_episodes, ray=ray, ray_workers=args.workers if ray else None,
                       command=f"swarmsearch bench ray-train ({'ray' if ray else 'local'})")


def _figures(result: Any) -> dict:
    training, evaluation = result.training, result.evaluation
    return {"wall_s": training["wall_s"], "uav_steps": training["uav_steps"],
            "uav_steps_per_s": training["uav_steps_per_s"], "iterations": training["iterations"],
            "greedy_success_rate": evaluation.get("success_rate"), "run_dir": str(result.run_dir),
            **({"ray": training["ray"]} if "ray" in training else {})}


def run(args: argparse.Namespace) -> int:
    from policy.train.api import train
    from sitl_bridge.commands.ray_options import ray_cluster

    stamp = time.strftime("%Y%m%d-%H%M%S")
    out = Path(args.out) if args.out else Path("runs") / f"bench-ray-train-{stamp}"
    report: dict[str, Any] = {
        "scenario": args.scenario, "seed": args.seed, "uav_steps": args.uav_steps, "n_envs": args.n_envs,
        "workers": args.workers, "ray": args.ray, "device": args.device,
        "machine": {"cpus": os.cpu_count(), "load_average_1min_at_start": _load(), "platform": platform.platform(),
                    "python": platform.python_version()},
        "runs": {}}
    with ray_cluster(args.ray, args.workers) as cluster:  # checked before either run starts
        report["cluster_cpus"] = cluster.cpus
        if not args.skip_local:
            log.info("single process: %s, %d UAV-steps", args.scenario, args.uav_steps)
            report["runs"]["local"] = _figures(train(_config(args, out / "local", None), clock=time.perf_counter))
        log.info("Ray, %d workers: %s, %d UAV-steps", args.workers, args.scenario, args.uav_steps)
        report["runs"]["ray"] = _figures(train(_config(args, out / "ray", args.ray), clock=time.perf_counter))
    report["machine"]["load_average_1min_at_end"] = _load()
    ray_run = report["runs"]["ray"]
    timing = ray_run["ray"]["timing"]
    report["ray_overhead_share"] = round(timing["ray_overhead_s"] / max(ray_run["wall_s"], 1e-9), 4)
    if "local" in report["runs"]:
        report["ray_speed_vs_local"] = round(ray_run["uav_steps_per_s"] / report["runs"]["local"]["uav_steps_per_s"],
                                             3)
    report["learning_curve"] = str(_plot(out, report["runs"]))
    (out / "bench.json").write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
    print(json.dumps(report, indent=2) if args.json else _table(report))  # noqa: T201
    return 0


def _load() -> float | None:
    try:
        return round(os.getloadavg()[0], 2)
    except OSError:
        return None


def _plot(out: Path, runs: dict) -> Path:
    import numpy as np

    from policy.plots import plot_curves
    from policy.train.metrics_log import column, read_csv

    def smooth(values: np.ndarray, width: int = 5) -> np.ndarray:
        out = np.full_like(values, np.nan)
        for i in range(len(values)):
            window = values[max(0, i - width + 1):i + 1]
            window = window[np.isfinite(window)]
            out[i] = window.mean() if window.size else np.nan
        return out

    series = {}
    for name, figures in runs.items():
        rows = read_csv(Path(figures["run_dir"]) / "metrics.csv")
        label = "single process" if name == "local" else f"Ray, {figures['ray']['workers']} workers"
        series[label] = (column(rows, "uav_steps"), smooth(column(rows, "success_rate")))
    return plot_curves(series, out / "learning_curve.png", "Training success (sampled actions)", "UAV-steps",
                       "success rate (running mean, 5 iterations)")


def _table(report: dict) -> str:
    lines = [f"scenario {report['scenario']}, seed {report['seed']}, {report['uav_steps']} UAV-steps, "
             f"{report['n_envs']} worlds, {report['cluster_cpus']} cluster CPUs, load "
             f"{report['machine']['load_average_1min_at_start']} -> {report['machine']['load_average_1min_at_end']}",
             f"{'run':16} {'wall s':>8} {'UAV-steps/s':>12} {'greedy success':>15}"]
    for name, fig in report["runs"].items():
        label = "single process" if name == "local" else f"Ray x{report['workers']}"
        success = fig["greedy_success_rate"]
        lines.append(f"{label:16} {fig['wall_s']:8.1f} {fig['uav_steps_per_s']:12d} "
                     f"{'-' if success is None else f'{success:.1%}':>15}")
    t = report["runs"]["ray"]["ray"]["timing"]
    lines.append(f"Ray time split over {t['iterations']} iterations: waiting for rollouts {t['collect_s']:.1f} s "
                 f"(slowest worker's own rollout {t['slowest_rollout_s']:.1f} s), updates {t['update_s']:.1f} s, "
                 f"overhead {t['ray_overhead_s']:.1f} s ({report['ray_overhead_share']:.1%} of the wall clock)")
    if "ray_speed_vs_local" in report:
        lines.append(f"Ray's UAV-steps/s against the single process: x{report['ray_speed_vs_local']}")
    lines.append(f"learning curves: {report['learning_curve']}")
    return "\n".join(lines)
