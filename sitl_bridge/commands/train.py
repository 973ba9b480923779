"""``swarmsearch train``: train a search policy (PPO by default, or the paper's Algorithm 1)."""

from __future__ import annotations

import argparse
import json
import logging
import shlex
import sys
import time

HELP = "train a search policy on a scenario (PPO, or --algo paper for Algorithm 1)"
DESCRIPTION = """Train a search policy and write it, with its logs, to a run folder.

The run folder gets run.json, metrics.csv (one row per iteration), blocks.csv (averages per
100 episodes, the paper's Figure 5), checkpoint.pt (replaced atomically; --resume continues
from it after a kill), policy.npz (the artifact, evaluated greedily on --eval-episodes seeded
episodes) and summary.json.

algorithms:
  ppo    (default) PPO, one network shared by all UAVs with a one-hot agent index, GAE with a
         learned baseline, observation normalisation, entropy bonus; fast and stable.
  paper  Algorithm 1 as written: one network per UAV, epsilon-greedy from epsilon = 0.5,
         discounted returns (eq. 6), loss of eq. 20, plain gradient ascent (eq. 22); stops by
         the variance rule or at --episodes (the paper's 10^6).

examples:
  swarmsearch train --scenario paper --seed 0 --out runs/paper
  swarmsearch train --scenario paper --algo paper --max-seconds 300 --out runs/paper-alg1
  swarmsearch train --scenario paper --out runs/paper --resume
  swarmsearch train --scenario paper --ablate-avoidance --out runs/paper-ablation"""

log = logging.getLogger(__name__)


def _hidden(text: str) -> tuple[int, ...]:
    try:
        sizes = tuple(int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--hidden takes sizes like 64,64, got {text!r}") from None
    if not sizes or min(sizes) < 1:
        raise argparse.ArgumentTypeError(f"--hidden sizes must be positive, got {text!r}")
    return sizes


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", required=True, help="shipped scenario name or path to a .toml file")
    parser.add_argument("--algo", choices=("ppo", "paper"), default="ppo", help="training algorithm (default ppo)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the environments and networks")
    parser.add_argument("--out", required=True, help="run folder (created)")
    parser.add_argument("--resume", action="store_true", help="continue the run in --out from its checkpoint")
    parser.add_argument("--device", default="auto", help="auto (CUDA if present), cpu or cuda[:N]")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1: the env "
                        "and the small networks interleave best on one thread)")
    budget = parser.add_argument_group("budget (first limit reached ends training)")
    budget.add_argument("--episodes", type=int, help="episode budget (paper default: 1000000)")
    budget.add_argument("--uav-steps", type=int, help="UAV-step budget (ppo default: 20000000)")
    budget.add_argument("--max-seconds", type=float, help="wall-clock budget for training, seconds")
    budget.add_argument("--stop-at-success", type=float, metavar="RATE",
                        help="stop once the last 1000 training episodes reach RATE success, no collision")
    budget.add_argument("--no-stopping-rule", action="store_true", help="ignore the paper's variance rule")
    hyper = parser.add_argument_group("hyper-parameters (defaults per algorithm)")
    hyper.add_argument("--n-envs", type=int, help="worlds stepped together (ppo 64, paper 16)")
    hyper.add_argument("--lr", type=float, help="learning rate (ppo Adam 3e-4, paper eta of eq. 22: 1e-4)")
    hyper.add_argument("--hidden", type=_hidden, help="hidden layer sizes, e.g. 64,64")
    hyper.add_argument("--gamma", type=float, help="discount (default: the scenario's, 0.99)")
    hyper.add_argument("--n-steps", type=int, help="ppo: steps per rollout (64)")
    hyper.add_argument("--epochs", type=int, help="ppo: passes over each rollout (4)")
    hyper.add_argument("--minibatches", type=int, help="ppo: minibatches per pass (4)")
    hyper.add_argument("--ent-coef", type=float, help="ppo: entropy bonus coefficient (0.01)")
    hyper.add_argument("--ent-coef-final", type=float, help="ppo: entropy coefficient at the end of --anneal")
    hyper.add_argument("--anneal", type=int, metavar="UAV_STEPS",
                       help="ppo: anneal lr (to 5%%) and entropy coefficient over this many UAV-steps")
    hyper.add_argument("--central-critic", action="store_true", help="ppo: critic sees every UAV's observation")
    hyper.add_argument("--team-reward", type=float, metavar="SHARE",
                       help="ppo: share (0-1) of each UAV's training reward that is its team's mean reward (0)")
    hyper.add_argument("--epsilon-decay-episodes", type=float, help="paper: epsilon decay constant (5000)")
    hyper.add_argument("--stop-threshold", type=float, help="paper: variance threshold of the stopping rule (25)")
    hyper.add_argument("--stop-window", type=int, help="paper: 100-episode blocks in the variance window (10)")
    parser.add_argument("--ablate-avoidance", action="store_true",
                        help="drop the avoidance and collision rewards (r3, r4) and the reflex (Figure 8)")
    parser.add_argument("--eval-episodes", type=int, default=1000, help="greedy evaluation episodes at the end")
    parser.add_argument("--checkpoint-every", type=float, default=30.0, help="seconds between checkpoints")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def _config(args: argparse.Namespace):
    from policy.train.paper_algorithm import PaperConfig
    from policy.train.ppo import PPOConfig

    common = {"n_envs": args.n_envs, "lr": args.lr, "hidden": args.hidden, "gamma": args.gamma,
              "ablate_avoidance": args.ablate_avoidance}
    if args.algo == "paper":
        extra = {"epsilon_decay_episodes": args.epsilon_decay_episodes, "stop_threshold": args.stop_threshold,
                 "stop_window": args.stop_window}
        cls = PaperConfig
    else:
        extra = {"n_steps": args.n_steps, "epochs": args.epochs, "minibatches": args.minibatches,
                 "ent_coef": args.ent_coef, "ent_coef_final": args.ent_coef_final,
                 "anneal_uav_steps": args.anneal, "central_critic": args.central_critic or None,
                 "team_reward": args.team_reward}
        cls = PPOConfig
    given = {k: v for k, v in {**common, **extra}.items() if v is not None}
    return cls(**given)


def run(args: argparse.Namespace) -> int:
    summary = train(args)
    print(json.dumps({"stopped_because": summary["stopped_because"], "policy": summary["policy"],  # noqa: T201
                      "training": {k: summary["training"][k] for k in
                                   ("episodes", "uav_steps", "wall_s", "uav_steps_per_s", "reached_0.99_in_training")},
                      "evaluation": summary["evaluation"]}, indent=2))
    return 0


def train(args: argparse.Namespace) -> dict:
    """Run the training the parsed ``args`` describe; returns the run's summary.json dict."""
    import torch

    from policy.train.base import resolve_device
    from policy.train.loop import Budget, RunSetup, run_training
    from policy.train.paper_algorithm import PaperTrainer
    from policy.train.ppo import PPOTrainer
    from sim.scenario import load_scenario

    torch.set_num_threads(max(1, args.threads))
    scenario = load_scenario(args.scenario)
    device = resolve_device(args.device)
    config = _config(args)
    trainer_cls = PaperTrainer if args.algo == "paper" else PPOTrainer
    trainer = trainer_cls(scenario, config, seed=args.seed, device=device)
    budget = Budget(
        max_episodes=args.episodes if args.episodes is not None else (1_000_000 if args.algo == "paper" else None),
        max_uav_steps=args.uav_steps if args.uav_steps is not None else (None if args.algo == "paper" else 20_000_000),
        max_seconds=args.max_seconds, stop_at_success=args.stop_at_success,
        use_stopping_rule=not args.no_stopping_rule)
    command = "swarmsearch " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if sys.argv[1:2] == ["train"] \
        else f"swarmsearch train {args.scenario} (API)"
    setup = RunSetup(run_dir=args.out, scenario=scenario, command=command, seed=args.seed, device=str(device),
                     eval_episodes=args.eval_episodes, checkpoint_every_s=args.checkpoint_every)
    with _progress_bar(budget, disabled=args.no_progress) as on_progress:
        return run_training(trainer, setup, budget, clock=time.perf_counter, resume=args.resume,
                            on_progress=on_progress)


class _progress_bar:  # noqa: N801 - used as a context manager like open()
    """tqdm over the budget's main unit, with the run's figures as postfix."""

    def __init__(self, budget, disabled: bool) -> None:
        from tqdm import tqdm

        if budget.max_episodes is not None:
            self.unit, total = "episodes", budget.max_episodes
        else:
            self.unit, total = "uav_steps", budget.max_uav_steps
        self.bar = tqdm(total=total, unit=" " + self.unit.replace("_", "-"), disable=disabled,
                        dynamic_ncols=True, unit_scale=True, file=sys.stderr)
        self.last = 0
        self.figures = {"return": "-", "found": "-", "success": "-"}

    def __enter__(self):
        return self.update

    def __exit__(self, *exc) -> None:
        self.bar.close()

    def update(self, row: dict) -> None:
        value = row[self.unit]
        self.bar.update(value - self.last)
        self.last = value
        if row["mean_return"] == row["mean_return"]:  # not NaN: this iteration finished episodes
            self.figures = {"return": f"{row['mean_return']:.1f}", "found": f"{row['targets_found']:.2f}",
                            "success": f"{row['success_rate']:.3f}"}
        self.bar.set_postfix({"ep": row["episodes"], **self.figures,
                              "uav-steps/s": f"{row['uav_steps_per_s']:.0f}"}, refresh=False)
