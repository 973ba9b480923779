"""``swarmsearch bench train``: the training figures of issue 3 on one scenario.

For each algorithm asked (default ``ppo`` then ``paper``) a fresh run is trained into
``OUT/ALGO`` with the same seed and the same wall-clock budget (``--max-seconds``, default 300:
the issue's five minutes on this machine), then its artifact is evaluated greedily on
``--eval-episodes`` seeded episodes (the train command's own evaluation). PPO also stops early
once its last 1000 training episodes reach 99 % success without a collision (the milestone
:mod:`policy.train.loop` records); Algorithm 1 stops by its own variance rule or by the clock.
``--uav-steps`` / ``--episodes`` add budgets that do not depend on the machine's speed (the
tests use them). Each run goes through :func:`policy.train.api.train`.

Reported per algorithm: why it stopped, wall clock, episodes and UAV-steps, throughput
(UAV-steps per second of training), that milestone (wall clock, episodes, UAV-steps; null when
never), and the greedy evaluation (success with its Wilson interval, collisions per episode,
mean steps to find all).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import platform
import time
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from policy.train.api import TrainResult
    from policy.train.config import TrainConfig

HELP = "training figures: time to 99 %% success, throughput, greedy evaluation (issue 3)"
DESCRIPTION = """Train each algorithm from scratch on a scenario with the same seed and time budget,
then evaluate its policy greedily; print the figures (JSON with --json). Run folders are kept
under --out for `swarmsearch plot`.

examples:
  OMP_NUM_THREADS=1 swarmsearch bench train --scenario paper --json
  swarmsearch bench train --scenario paper --algo ppo --max-seconds 120 --eval-episodes 200"""

log = logging.getLogger(__name__)

ALGOS = ("ppo", "paper")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", default="paper", help="shipped scenario name or .toml path (default paper)")
    parser.add_argument("--algo", action="append", choices=ALGOS,
                        help="algorithm to measure; repeat for several (default: ppo and paper)")
    parser.add_argument("--seed", type=int, default=0, help="training seed (default 0)")
    parser.add_argument("--max-seconds", type=float, default=300.0,
                        help="wall-clock training budget per algorithm, seconds (default 300)")
    parser.add_argument("--uav-steps", type=int, default=None,
                        help="also stop each run after this many UAV-steps (a budget that does not depend "
                        "on the machine's speed)")
    parser.add_argument("--episodes", type=int, default=None, help="also stop each run after this many episodes")
    parser.add_argument("--eval-episodes", type=int, default=1000, help="greedy evaluation episodes (default 1000)")
    parser.add_argument("--out", default=None,
                        help="folder for the run folders (default runs/bench-train-<scenario>-<time>, "
                        "a new one each run)")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")


def _train_config(args: argparse.Namespace, algo: str, run_dir: Path) -> TrainConfig:
    """The training of one measured run: PPO also stops at the 99 % milestone, and has no
    UAV-step limit of its own unless ``--uav-steps`` gives one."""
    from policy.train.config import TrainConfig

    ppo_steps = args.uav_steps if args.uav_steps is not None else 10**12
    return TrainConfig(scenario=args.scenario, out=run_dir, algo=algo, seed=args.seed, max_seconds=args.max_seconds,
                       episodes=args.episodes, uav_steps=ppo_steps if algo == "ppo" else args.uav_steps,
                       stop_at_success=0.99 if algo == "ppo" else None, eval_episodes=args.eval_episodes)


def _figures(result: TrainResult) -> dict:
    training, evaluation = result.training, result.evaluation
    keys = ("success_rate", "success_ci95", "collisions_per_episode", "mean_steps_to_find_all", "episodes")
    return {
        "stopped_because": result.stopped_because,
        "wall_s": training["wall_s"], "episodes": training["episodes"], "uav_steps": training["uav_steps"],
        "uav_steps_per_s": training["uav_steps_per_s"],
        "reached_0.99_in_training": training["reached_0.99_in_training"],
        "greedy_evaluation": {k: evaluation.get(k) for k in keys},
        "run_dir": str(result.run_dir),
    }


def run(args: argparse.Namespace) -> int:
    from policy.train.api import train

    algos = args.algo or list(ALGOS)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    out = Path(args.out) if args.out else Path("runs") / f"bench-train-{Path(args.scenario).stem}-{stamp}"
    report: dict = {"scenario": args.scenario, "seed": args.seed, "max_seconds": args.max_seconds,
                    "uav_steps": args.uav_steps, "episodes": args.episodes,
                    "machine": {"cpus": os.cpu_count(), "platform": platform.platform(),
                                "python": platform.python_version()},
                    "algos": {}}
    for algo in algos:
        log.info("training %s on %s for at most %.0f s", algo, args.scenario, args.max_seconds)
        result = train(_train_config(args, algo, out / algo), clock=time.perf_counter)
        report["algos"][algo] = _figures(result)
    if args.json:
        print(json.dumps(report, indent=2))  # noqa: T201
    else:
        print(_table(report))  # noqa: T201
    return 0


def _table(report: dict) -> str:
    lines = [f"scenario {report['scenario']}, seed {report['seed']}, budget {_budget_text(report)}",
             f"{'algo':6} {'stopped':22} {'wall s':>7} {'episodes':>9} {'UAV-steps':>11} {'steps/s':>8} "
             f"{'0.99 at s':>12} {'eval success':>12} {'coll/ep':>8}"]
    for algo, fig in report["algos"].items():
        reached = fig["reached_0.99_in_training"]
        reached_s = f"{reached['elapsed_s']:.1f}" if reached else "never"
        ev = fig["greedy_evaluation"]
        lines.append(f"{algo:6} {fig['stopped_because']:22} {fig['wall_s']:7.1f} {fig['episodes']:9d} "
                     f"{fig['uav_steps']:11d} {fig['uav_steps_per_s']:8d} "
                     f"{reached_s:>12} "
                     f"{ev['success_rate'] * 100:11.1f}% {ev['collisions_per_episode']:8.3f}")
    return "\n".join(lines)


def _budget_text(report: dict) -> str:
    parts = [f"{report['max_seconds']:.0f} s"]
    parts += [f"{report[key]} {key.replace('_', '-')}" for key in ("uav_steps", "episodes") if report[key] is not None]
    return ", ".join(parts)
