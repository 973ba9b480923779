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

Where the training time went (:mod:`policy.train.phases`, wall clock): ``env_s`` stepping the
env, ``act_s`` the rest of collecting experience (normalising observations, the networks'
forward, sampling, rewards, buffers, advantages), ``update_s`` the learning step, ``other_s``
the training loop's own bookkeeping (logs, checkpoints); the four sum to ``wall_s``.
``load_1min`` is the machine's 1-minute load average before and after the run (other
processes share the cores: compare figures measured under the same load).

``anchor``, measured just before the runs under the same load: by default the env alone on
the same scenario, ``n_envs`` worlds and seed, stepped with random actions for
``--anchor-seconds`` (``swarmsearch bench env``'s measurement): what a trainer's UAV-steps/s
would be if acting and learning cost nothing (``uav_steps_per_s`` wall clock,
``cpu_uav_steps_per_s`` from this process's CPU time). With ``--against REV``, the PPO trainer
of git revision REV instead (for example ``aebfe55``, the trainer before issue 16): that
revision's own ``swarmsearch train`` with this run's scenario, seed and budgets (no
evaluation), run from a ``git archive`` of it in a fresh process after its numba kernels are
compiled, so the old and the new trainer are measured back to back on the same machine.
"""

from __future__ import annotations

import argparse
import io
import json
import logging
import os
import platform
import subprocess
import sys
import tarfile
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from policy.train.phases import PhaseTimes

if TYPE_CHECKING:
    from policy.train.api import TrainResult
    from policy.train.config import TrainConfig

HELP = "training figures: time to 99 %% success, throughput, greedy evaluation (issue 3)"
DESCRIPTION = """Train each algorithm from scratch on a scenario with the same seed and time budget,
then evaluate its policy greedily; print the figures (JSON with --json). Run folders are kept
under --out for `swarmsearch plot`.

Each run reports its UAV-steps/s split into env, acting and update time, beside the env
alone (the anchor) measured just before under the same load.

examples:
  OMP_NUM_THREADS=1 swarmsearch bench train --scenario paper --json
  swarmsearch bench train --scenario paper --algo ppo --max-seconds 120 --eval-episodes 200
  swarmsearch bench train --scenario large --algo ppo --uav-steps 300000 --eval-episodes 0 --against aebfe55"""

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
    parser.add_argument("--threads", type=int, default=1,
                        help="CPU threads of the PPO update (swarmsearch train --threads; default 1)")
    parser.add_argument("--anchor-seconds", type=float, default=3.0,
                        help="seconds the env alone is timed for the anchor figure (default 3; 0 skips it)")
    parser.add_argument("--against", metavar="REV",
                        help="anchor: the PPO trainer of this git revision (e.g. aebfe55, before issue 16), "
                        "trained with the same seed and budgets just before, instead of the env alone")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")


def _train_config(args: argparse.Namespace, algo: str, run_dir: Path, **settings: Any) -> TrainConfig:
    """The training of one measured run: PPO also stops at the 99 % milestone, and has no
    UAV-step limit of its own unless ``--uav-steps`` gives one; ``settings`` are more fields."""
    from policy.train.config import TrainConfig

    ppo_steps = args.uav_steps if args.uav_steps is not None else 10**12
    return TrainConfig(scenario=args.scenario, out=run_dir, algo=algo, seed=args.seed, max_seconds=args.max_seconds,
                       episodes=args.episodes, uav_steps=ppo_steps if algo == "ppo" else args.uav_steps,
                       stop_at_success=0.99 if algo == "ppo" else None, eval_episodes=args.eval_episodes,
                       threads=args.threads, **settings)


def _figures(result: TrainResult, phases: PhaseTimes, load_1min: list[float]) -> dict:
    training, evaluation = result.training, result.evaluation
    keys = ("success_rate", "success_ci95", "collisions_per_episode", "mean_steps_to_find_all", "episodes")
    split = {k: round(v, 3) for k, v in phases.split().items()}
    measured = sum(split.values())
    return {
        "stopped_because": result.stopped_because,
        "wall_s": training["wall_s"], "episodes": training["episodes"], "uav_steps": training["uav_steps"],
        "uav_steps_per_s": training["uav_steps_per_s"],
        **split, "other_s": round(max(0.0, training["wall_s"] - measured), 3),
        "load_1min": load_1min,
        "reached_0.99_in_training": training["reached_0.99_in_training"],
        "greedy_evaluation": {k: evaluation.get(k) for k in keys},
        "run_dir": str(result.run_dir),
    }


def _anchor(args: argparse.Namespace) -> dict | None:
    """The env alone (random actions) with PPO's worlds, timed as ``swarmsearch bench env`` does."""
    if args.anchor_seconds <= 0:
        return None
    from policy.train.ppo import PPOConfig
    from sim.scenario import load_scenario
    from sitl_bridge.tools.bench.env_bench import time_env

    n_envs = PPOConfig().n_envs
    timed = time_env(load_scenario(args.scenario), n_envs, args.anchor_seconds, 3, args.seed, "auto")
    return {"kind": "env alone, random actions", "n_envs": n_envs, "backend": timed["backend"],
            "uav_steps_per_s": round(timed["uav_steps_per_s"]),
            "cpu_uav_steps_per_s": round(timed["cpu_uav_steps_per_s"]), "load_1min": _load()}


def _revision_tree(rev: str, out: Path) -> Path:
    """The source tree of git revision ``rev`` of this checkout, extracted under ``out`` (once)."""
    repo = Path(__file__).resolve().parents[3]
    commit = subprocess.run(["git", "-C", str(repo), "rev-parse", "--verify", "--quiet", f"{rev}^{{commit}}"],
                            capture_output=True, text=True, check=False)
    if commit.returncode != 0:
        raise ValueError(f"--against {rev}: not a revision of the git checkout at {repo}")
    src = out / f"against-{commit.stdout.strip()[:12]}" / "src"
    if not (src / "sitl_bridge").is_dir():
        archive = subprocess.run(["git", "-C", str(repo), "archive", "--format=tar", commit.stdout.strip()],
                                 capture_output=True, check=True)
        src.mkdir(parents=True, exist_ok=True)
        with tarfile.open(fileobj=io.BytesIO(archive.stdout)) as tar:
            tar.extractall(src, filter="data")
    return src


_WARM_UP = """import sys, numpy as np
from sim.env import SearchEnv
from sim.scenario import load_scenario
env = SearchEnv(load_scenario(sys.argv[1]), n_envs=2, seed=0)
env.reset()
discrete = env.action_set.n is not None
env.step(np.zeros((2, env.n_uav) if discrete else (2, env.n_uav, 3), np.int64 if discrete else np.float64))
"""


def _run_quietly(command: list[str], cwd: Path, env: dict[str, str]) -> None:
    """Run ``command`` with its output kept out of this command's (its JSON goes to stdout);
    a failure raises with the end of what it wrote."""
    done = subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        tail = (done.stderr or done.stdout).strip().splitlines()[-5:]
        raise RuntimeError(f"the revision's command failed (exit {done.returncode}): " + " | ".join(tail))


def _against(args: argparse.Namespace, out: Path) -> dict:
    """The PPO trainer of revision ``--against`` with this run's scenario, seed and budgets."""
    src = _revision_tree(args.against, out)
    scenario = str(Path(args.scenario).resolve()) if Path(args.scenario).is_file() else args.scenario
    env = {**os.environ, "PYTHONPATH": str(src)}
    _run_quietly([sys.executable, "-c", _WARM_UP, scenario], src, env)  # numba compiles its kernels
    run_dir = out / "ppo-against"
    budget = ["--max-seconds", str(args.max_seconds), "--stop-at-success", "0.99",
              "--uav-steps", str(args.uav_steps if args.uav_steps is not None else 10**12)]
    budget += ["--episodes", str(args.episodes)] if args.episodes is not None else []
    log.info("training the PPO trainer of %s on %s for at most %.0f s", args.against, args.scenario, args.max_seconds)
    before = _load()
    _run_quietly([sys.executable, "-m", "sitl_bridge", "train", "--scenario", scenario, "--seed", str(args.seed),
                  "--out", str(run_dir.resolve()), *budget, "--threads", str(args.threads),
                  "--eval-episodes", "0", "--no-progress"], src, env)
    training = json.loads((run_dir / "summary.json").read_text(encoding="utf-8"))["training"]
    return {"kind": f"the PPO trainer of {args.against}", "revision": args.against,
            **{k: training[k] for k in ("stopped_because", "wall_s", "episodes", "uav_steps", "uav_steps_per_s")},
            "load_1min": [before, _load()], "run_dir": str(run_dir)}


def _load() -> float:
    return round(os.getloadavg()[0], 2)


def _measured_run(args: argparse.Namespace, name: str, algo: str, run_dir: Path, **settings: Any) -> dict:
    """Train one run with its phases timed; ``settings``: more ``TrainConfig`` fields."""
    from policy.train.api import train

    log.info("training %s on %s for at most %.0f s", name, args.scenario, args.max_seconds)
    phases = PhaseTimes(time.perf_counter)
    before = _load()
    result = train(_train_config(args, algo, run_dir, **settings), clock=time.perf_counter, phases=phases)
    return _figures(result, phases, [before, _load()])


def run(args: argparse.Namespace) -> int:
    algos = args.algo or list(ALGOS)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    out = Path(args.out) if args.out else Path("runs") / f"bench-train-{Path(args.scenario).stem}-{stamp}"
    report: dict = {"scenario": args.scenario, "seed": args.seed, "max_seconds": args.max_seconds,
                    "uav_steps": args.uav_steps, "episodes": args.episodes, "threads": args.threads,
                    "machine": {"cpus": os.cpu_count(), "platform": platform.platform(),
                                "python": platform.python_version()},
                    "anchor": _against(args, out) if args.against else _anchor(args), "algos": {}}
    for algo in algos:
        report["algos"][algo] = _measured_run(args, algo, algo, out / algo)
    if args.json:
        print(json.dumps(report, indent=2))  # noqa: T201
    else:
        print(_table(report))  # noqa: T201
    return 0


def _table(report: dict) -> str:
    lines = [f"scenario {report['scenario']}, seed {report['seed']}, budget {_budget_text(report)}",
             f"{'algo':16} {'stopped':22} {'wall s':>7} {'episodes':>9} {'UAV-steps':>11} {'steps/s':>8} "
             f"{'env s':>7} {'act s':>7} {'update s':>8} {'other s':>7} {'load':>10} "
             f"{'0.99 at s':>10} {'eval success':>12} {'coll/ep':>8}"]
    for algo, fig in report["algos"].items():
        reached = fig["reached_0.99_in_training"]
        reached_s = f"{reached['elapsed_s']:.1f}" if reached else "never"
        ev = fig["greedy_evaluation"]
        success = f"{ev['success_rate'] * 100:11.1f}%" if ev.get("success_rate") is not None else f"{'-':>12}"
        collisions = f"{ev['collisions_per_episode']:8.3f}" if ev.get("collisions_per_episode") is not None \
            else f"{'-':>8}"
        load = "/".join(f"{x:.1f}" for x in fig["load_1min"])
        lines.append(f"{algo:16} {fig['stopped_because']:22} {fig['wall_s']:7.1f} {fig['episodes']:9d} "
                     f"{fig['uav_steps']:11d} {fig['uav_steps_per_s']:8d} "
                     f"{fig['env_s']:7.2f} {fig['act_s']:7.2f} {fig['update_s']:8.2f} {fig['other_s']:7.2f} "
                     f"{load:>10} {reached_s:>10} {success} {collisions}")
    anchor = report.get("anchor")
    if anchor and "revision" in anchor:
        load = "/".join(f"{x:.1f}" for x in anchor["load_1min"])
        lines.append(f"anchor: {anchor['kind']}: {anchor['uav_steps']} UAV-steps in {anchor['wall_s']:.1f} s, "
                     f"{anchor['uav_steps_per_s']} UAV-steps/s, load {load}")
    elif anchor:
        lines.append(f"anchor: the env alone ({anchor['n_envs']} worlds, {anchor['backend']}, random actions) "
                     f"{anchor['uav_steps_per_s']} UAV-steps/s, load {anchor['load_1min']:.1f}")
    return "\n".join(lines)


def _budget_text(report: dict) -> str:
    parts = [f"{report['max_seconds']:.0f} s"]
    parts += [f"{report[key]} {key.replace('_', '-')}" for key in ("uav_steps", "episodes") if report[key] is not None]
    return ", ".join(parts)
