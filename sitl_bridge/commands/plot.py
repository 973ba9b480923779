"""``swarmsearch plot RUN_DIR``: the paper's figures (5a, 5b, 6, 7, 8) from a training run."""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path

HELP = "draw the paper's figures (reward, targets, loss, 3D trajectories, ablation) for a run"
DESCRIPTION = """Draw PNG figures like the paper's from a run folder written by `swarmsearch train`.

  fig5a_reward.png    average return per 100 episodes        (blocks.csv)
  fig5b_targets.png   targets found per 100 episodes         (blocks.csv)
  fig6_loss.png       training loss                          (metrics.csv)
  fig7_trajectories.png  3D paths, obstacles and targets at chosen steps of one episode
  fig8_ablation.png   a policy trained with --ablate-avoidance flown without the reflex,
                      crashes marked (from --ablation DIR, or RUN_DIR itself if it is one)
  compare_success.png with --compare: training success (left) and targets found per
                      episode (right) against UAV-steps of RUN_DIR and each compared
                      run, overlaid                                      (metrics.csv)

examples:
  swarmsearch plot runs/paper
  swarmsearch plot runs/paper --ablation runs/paper-ablation --steps 0,20,40,60
  swarmsearch plot runs/new --compare runs/old --out plots/"""

log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run_dir", help="a run folder written by swarmsearch train")
    parser.add_argument("--ablation", help="run folder of a --ablate-avoidance run for Figure 8")
    parser.add_argument("--steps", help="time steps for the Figure 7 panels, e.g. 0,20,40 (default: 5 even steps)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the episode drawn in Figures 7 and 8")
    parser.add_argument("--compare", action="append", default=[], metavar="RUN_DIR",
                        help="another run folder whose training success against UAV-steps is drawn over "
                        "RUN_DIR's in compare_success.png (repeat for more)")
    parser.add_argument("--out", help="folder for the PNGs (default RUN_DIR/plots)")


def _run_info(run_dir: Path):
    from sim.scenario import load_scenario

    record_path = run_dir / "run.json"
    if not record_path.is_file():
        raise ValueError(f"{run_dir}: not a training run folder (no run.json)")
    record = json.loads(record_path.read_text(encoding="utf-8"))
    scen = record["scenario"]
    try:
        scenario = load_scenario(scen["name"])
        if scenario.sha256 != scen["sha256"]:
            scenario = load_scenario(scen["source"])
    except ValueError:
        scenario = load_scenario(scen["source"])
    return record, scenario


def _trajectory(run_dir: Path, seed: int, want_collision: bool):
    from policy.policy_controller import RuntimeController
    from policy.rollout import record_episode
    from policy.runtime.numpy_runtime import PolicyRuntime

    record, scenario = _run_info(run_dir)
    # greedy, as before; a controller carries a recurrent policy's state through the episode
    runtime = RuntimeController(PolicyRuntime.from_file(run_dir / "policy.npz", scenario=scenario))
    ablate = bool(record.get("ablate_avoidance"))
    first = None
    for s in range(seed, seed + (50 if want_collision else 1)):
        traj = record_episode(scenario, runtime, s, ablate_avoidance=ablate)
        first = first or traj
        if not want_collision or traj.episode["collisions"] > 0:
            return traj, scenario, s
    return first, scenario, seed


def _comparison(run_dir: Path, others: list[Path], out: Path, scenario_name: str) -> Path:
    from policy.plots import plot_success_comparison
    from policy.train.metrics_log import read_csv

    runs = [(folder.name, read_csv(folder / "metrics.csv")) for folder in [run_dir, *others]]
    return plot_success_comparison(runs, out / "compare_success.png",
                                   f"Training success per UAV-step ({scenario_name})")


def run(args: argparse.Namespace) -> int:
    from policy.plots import default_steps, plot_learning_curves, plot_trajectories
    from policy.train.metrics_log import read_csv

    run_dir = Path(args.run_dir)
    for folder in args.compare:
        if not (Path(folder) / "metrics.csv").is_file():
            raise ValueError(f"--compare {folder}: not a training run folder (no metrics.csv)")
    out = Path(args.out) if args.out else run_dir / "plots"
    out.mkdir(parents=True, exist_ok=True)
    record, scenario = _run_info(run_dir)
    label = f"{scenario.name}, --algo {record['algo']}"
    written = plot_learning_curves(read_csv(run_dir / "blocks.csv"), read_csv(run_dir / "metrics.csv"), out, label)
    if args.compare:
        written.append(_comparison(run_dir, [Path(d) for d in args.compare], out, scenario.name))
    if (run_dir / "policy.npz").is_file():
        traj, _, seed = _trajectory(run_dir, args.seed, want_collision=False)
        steps = [int(s) for s in args.steps.split(",")] if args.steps else default_steps(traj)
        written.append(plot_trajectories(traj, steps, scenario.space.size, out / "fig7_trajectories.png",
                                         f"{label}, episode seed {seed}"))
    ablation = Path(args.ablation) if args.ablation else (run_dir if record.get("ablate_avoidance") else None)
    if ablation is not None:
        traj, ab_scenario, seed = _trajectory(ablation, args.seed, want_collision=True)
        crash = traj.collided.any(axis=1).nonzero()[0]
        steps = [int(crash[0]) // 5, int(crash[0])] if crash.size else default_steps(traj, 2)
        written.append(plot_trajectories(traj, steps, ab_scenario.space.size, out / "fig8_ablation.png",
                                         f"no avoidance/collision reward ({ab_scenario.name}), seed {seed}"))
    for path in written:
        print(path)  # noqa: T201
    return 0
