"""``swarmsearch train``: train a search policy (PPO by default, or the paper's Algorithm 1)."""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import shlex
import sys
import time
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from policy.train.budget import Budget
    from policy.train.config import TrainConfig

HELP = "train a search policy on a scenario (PPO, or --algo paper for Algorithm 1)"
DESCRIPTION = r"""Train a search policy and write it, with its logs, to a run folder.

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
  swarmsearch train --scenario paper --ablate-avoidance --out runs/paper-ablation
  swarmsearch train --scenario large --memory gru --central-critic --out runs/large-gru
  swarmsearch train --scenario evasive --imitate lawnmower --imitate-uav-steps 4000000 \
      --imitate-handover 12000000 --out runs/evasive
  swarmsearch train --scenario evasive --advisor lawnmower --advice-coef 0.2 --imitate lawnmower \
      --imitate-uav-steps 3000000 --out runs/evasive-advised
  swarmsearch train --scenario large --ray --ray-workers 2 --out runs/large-ray
  swarmsearch train --scenario large --ray 10.0.0.1:6379 --ray-workers 32 --n-envs 512 --out runs/large-cluster

Ray (--ray, the [ray] extra): rollout workers are Ray actors, each stepping its share of the
--n-envs worlds with the current weights on one CPU; this process is the learner (on --device),
gathers their rollouts every iteration and sends the new weights back. Synchronous: the same
--seed and --ray-workers repeat the same run. A worker that dies is restarted and its rollout
collected again; checkpoints, --resume, the artifact and the progress bar are as without Ray.
The README's "Training on several machines: Ray" shows a cluster of N machines."""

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
    """The options of :class:`policy.train.config.TrainConfig`, each under its field name (``dest``);
    an option not given is left out of the namespace, so the defaults live in TrainConfig only."""
    from policy.advice import ADVISORS
    from policy.train.config import (
        ALGOS,
        DEFAULT_EPISODES,
        DEFAULT_IMITATE_UAV_STEPS,
        DEFAULT_UAV_STEPS,
        IMITATE_CHOICES,
        MEMORY_CHOICES,
        TrainConfig,
    )

    add = _adder(parser)
    parser.add_argument("--scenario", required=True, help="shipped scenario name or path to a .toml file")
    add("--algo", choices=ALGOS, help=f"training algorithm (default {TrainConfig.algo})")
    add("--seed", type=int, help=f"seed of the environments and networks (default {TrainConfig.seed})")
    parser.add_argument("--out", required=True, help="run folder (created)")
    add("--resume", action="store_true", help="continue the run in --out from its checkpoint")
    add("--device", metavar="{auto,cpu,cuda}", help="where the learner runs: auto (CUDA when torch sees a GPU), "
        f"cpu, or cuda (cuda:N for one of several); the envs always step on CPU cores (default {TrainConfig.device})")
    add("--threads", type=int, help=f"CPU threads of the PPO update (default {TrainConfig.threads}); "
        "the env and acting always run on one. On a quiet machine, the number of cores; on a "
        "busy one, 1. The weights do not depend on it (memoryless PPO)")
    budget = _adder(parser.add_argument_group("budget (first limit reached ends training)"))
    budget("--episodes", type=int, help=f"episode budget (paper default: {DEFAULT_EPISODES['paper']})")
    budget("--uav-steps", type=int, help=f"UAV-step budget (ppo default: {DEFAULT_UAV_STEPS['ppo']})")
    budget("--max-seconds", type=float, help="wall-clock budget for training, seconds")
    budget("--stop-at-success", type=float, metavar="RATE",
           help="stop once the last 1000 training episodes reach RATE success, no collision")
    budget("--no-stopping-rule", action="store_false", dest="use_stopping_rule",
           help="ignore the paper's variance rule")
    hyper = _adder(parser.add_argument_group("hyper-parameters (defaults per algorithm)"))
    hyper("--n-envs", type=int, help="worlds stepped together (ppo 64, paper 16)")
    hyper("--lr", type=float, help="learning rate (ppo Adam 3e-4, paper eta of eq. 22: 1e-4)")
    hyper("--hidden", type=_hidden, help="hidden layer sizes, e.g. 64,64")
    hyper("--gamma", type=float, help="discount (default: the scenario's, 0.99)")
    hyper("--n-steps", type=int, help="ppo: steps per rollout (64)")
    hyper("--epochs", type=int, help="ppo: passes over each rollout (4)")
    hyper("--minibatches", type=int, help="ppo: minibatches per pass (4)")
    hyper("--ent-coef", type=float, help="ppo: entropy bonus coefficient (0.01)")
    hyper("--ent-coef-final", type=float, help="ppo: entropy coefficient at the end of --anneal")
    hyper("--anneal", type=int, metavar="UAV_STEPS", dest="anneal_uav_steps",
          help="ppo: anneal lr (to 5%%) and entropy coefficient over this many UAV-steps")
    hyper("--central-critic", action="store_true", help="ppo: critic sees every UAV's observation")
    hyper("--team-reward", type=float, metavar="SHARE",
          help="ppo: share (0-1) of each UAV's training reward that is its team's mean reward (0)")
    hyper("--memory", choices=MEMORY_CHOICES, help="ppo: none (the MLP with an agent index, default) or gru "
          "(a recurrent actor over a permutation-invariant peer encoder, no agent index: flies any team size)")
    hyper("--imitate", choices=IMITATE_CHOICES, metavar="BASELINE",
          help="ppo: start by imitating this scripted baseline (" + ", ".join(IMITATE_CHOICES) + "): it flies "
          "the first --imitate-uav-steps, the actor learns its actions and the critic its returns, then PPO "
          "improves on it")
    hyper("--imitate-uav-steps", type=int, metavar="UAV_STEPS",
          help=f"ppo: UAV-steps of imitation before PPO (default {DEFAULT_IMITATE_UAV_STEPS:,} with --imitate)")
    hyper("--imitate-handover", type=int, metavar="UAV_STEPS", dest="imitate_handover_uav_steps",
          help="ppo: after the imitation, hand over gradually over this many UAV-steps: the expert flies the "
          "first part of each episode and the policy (PPO) the rest, the expert's part shrinking from the "
          "whole episode to nothing (Jump-Start RL); default: at once")
    hyper("--advisor", choices=ADVISORS, metavar="BASELINE",
          help="ppo: append this scripted baseline's action for each UAV (" + ", ".join(ADVISORS) + ") to its "
          "observation, in training and wherever the policy flies after (eval, the agent): the policy learns "
          "when to follow the planner and when to leave it")
    hyper("--advice-coef", type=float, metavar="WEIGHT",
          help="ppo, with --advisor: weight of the cross-entropy to the advisor's action in PPO's loss on every "
          "decision, a prior the policy leaves only where its advantages pay for it (default 0: none)")
    hyper("--advice-coef-final", type=float, metavar="WEIGHT",
          help="ppo, with --advice-coef and --anneal: the prior's weight at the end of --anneal, reached linearly "
          "(default: --advice-coef all along), so the policy can leave the advisor gradually")
    hyper("--no-agent-index", action="store_const", const=False, dest="agent_index",
          help="ppo, memoryless: no one-hot agent index in the policy's input, so the artifact flies any team "
          "size (default: the index, tied to the training team size)")
    hyper("--peer-pool", action="store_true",
          help="ppo: append the team pooled over every received peer (sim/peer_pool.py: the share of the peers "
          "in each of 8 directions, near and far, their mean offset and their number) to each UAV's "
          "observation, in training and wherever the policy flies after: a view of the whole team, the "
          "same for any team size and any order of the peers (default: the 3 nearest peers only)")
    hyper("--epsilon-decay-episodes", type=float, help="paper: epsilon decay constant (5000)")
    hyper("--stop-threshold", type=float, help="paper: variance threshold of the stopping rule (25)")
    hyper("--stop-window", type=int, help="paper: 100-episode blocks in the variance window (10)")
    add("--ablate-avoidance", action="store_true",
        help="drop the avoidance and collision rewards (r3, r4) and the reflex (Figure 8)")
    add("--eval-episodes", type=int,
        help=f"greedy evaluation episodes at the end (default {TrainConfig.eval_episodes})")
    add("--checkpoint-every", type=float, dest="checkpoint_every_s",
        help=f"seconds between checkpoints (default {TrainConfig.checkpoint_every_s:g})")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    from sitl_bridge.commands.ray_options import add_ray_arguments

    add_ray_arguments(parser, what="ppo: collect the rollouts on workers", suppress_defaults=True)


def _adder(group: argparse.ArgumentParser | argparse._ArgumentGroup):
    """``group.add_argument`` with no default: an option not given stays out of the namespace."""

    def add(*flags: str, **kwargs: object) -> None:
        group.add_argument(*flags, default=argparse.SUPPRESS, **kwargs)  # type: ignore[arg-type]

    return add


def train_config(args: argparse.Namespace, command: str | None = None) -> TrainConfig:
    """The :class:`TrainConfig` the parsed ``args`` describe (ValueError naming a bad option)."""
    from policy.train.config import TrainConfig

    given = {name: getattr(args, name) for name in TrainConfig.field_names()
             if name != "command" and hasattr(args, name)}
    return TrainConfig(**given, command=command)


def _command_line() -> str | None:
    """``swarmsearch train ...`` as typed, when this process is that command (for run.json)."""
    if sys.argv[1:2] == ["train"]:
        return "swarmsearch " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    return None


def run(args: argparse.Namespace) -> int:
    from policy.train.api import train
    from policy.train.base import resolve_device
    from sitl_bridge.commands.ray_options import ray_cluster

    config = train_config(args, command=_command_line())
    resolve_device(config.device)  # a GPU asked for where there is none: one line, exit 2, before any work
    with contextlib.ExitStack() as stack:
        if config.ray is not None:
            stack.enter_context(ray_cluster(config.ray, config.ray_workers))
        on_progress = stack.enter_context(_progress_bar(config.budget(), disabled=args.no_progress))
        result = train(config, clock=time.perf_counter, progress=on_progress)
    print(json.dumps({"stopped_because": result.stopped_because, "policy": str(result.artifact_path),  # noqa: T201
                      "training": {k: result.training[k] for k in
                                   ("episodes", "uav_steps", "wall_s", "uav_steps_per_s", "reached_0.99_in_training")},
                      "evaluation": result.evaluation}, indent=2))
    return 0


class _progress_bar:  # noqa: N801 - used as a context manager like open()
    """tqdm over the budget's main unit, with the run's figures as postfix."""

    def __init__(self, budget: Budget, disabled: bool) -> None:
        from tqdm import tqdm

        total: int | None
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
