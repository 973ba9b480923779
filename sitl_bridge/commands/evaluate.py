"""``swarmsearch eval``: baselines and trained policies side by side on the same seeded episodes."""

from __future__ import annotations

import argparse
import contextlib
import functools
import json
import logging
import sys
from collections.abc import Callable
from typing import Any, TextIO

HELP = "evaluate baselines or trained policies on seeded episodes of a scenario"
DESCRIPTION = """Evaluate one or more policies on the same seeded episodes of a scenario and print a table
(one row per policy) or, with --json, one JSON object.

A policy is a baseline (random, lawnmower, greedy-frontier, bayes-search, noisy-lawnmower,
herding-sweep, drift-sweep, pooled-sweep), a shipped trained policy
name, a path to a .npz policy file, an .onnx model (--policy-meta gives the contract of one exported
without swarmsearch metadata) or python:package.module:factory; without --policy every baseline
runs. Episodes are paired: with the same --seed and --n-envs every policy meets the same worlds
(layouts, moving obstacles and moving targets), so rows compare like with like.

JSON shape: with one policy, the summary keys at top level (success_rate, success_ci95 [low, high],
mean_steps_to_find_all, p95_steps_to_find_all, collisions_per_episode, coverage, ...) plus scenario,
policy, seed, n_envs, mode. With several policies, also "policies": {name: summary, ...} and
"modes": {name: mode, ...}; the top-level summary keys are those of the first policy. Steps
statistics are over successful episodes (null when none succeeded); p95 is numpy's
linear-interpolated 95th percentile.

examples:
  swarmsearch eval --scenario paper-random --policy lawnmower --episodes 1000 --seed 0
  swarmsearch eval --scenario paper --policy random --policy greedy-frontier --policy lawnmower \\
      --episodes 200 --seed 0 --json
  swarmsearch eval --scenario large --policy lawnmower --policy bayes-search --episodes 200 --seed 0
  swarmsearch eval --scenario paper --policy paper --mode sampled --episodes 100 --csv runs/eval.csv
  swarmsearch eval --scenario paper --policy theirs.onnx --episodes 100 \\
      --policy-meta layout_version=3,obs_dim=105,action_set=paper5,n_actions=5   # a model without our metadata
  swarmsearch eval --scenario large --policy bayes-search --episodes 1000 --ray --ray-workers 2
  swarmsearch eval --scenario large --uavs 32 --policy lawnmower --policy runs/large-gru/policy.npz

--ray (the [ray] extra) runs the batches of --n-envs worlds on Ray workers, one batch at a time
each, and joins them in batch order: the same episodes and the very same figures as without it."""

log = logging.getLogger(__name__)

#: (header, summary key, format) of the table columns after the policy name.
TABLE_COLUMNS = (
    ("mode", "mode", "{}"),
    ("episodes", "episodes", "{:d}"),
    ("success", "success_rate", "{:.1%}"),
    ("ci95 low", "success_ci95_low", "{:.1%}"),
    ("ci95 high", "success_ci95_high", "{:.1%}"),
    ("mean steps", "mean_steps_to_find_all", "{:.1f}"),
    ("p95 steps", "p95_steps_to_find_all", "{:.1f}"),
    ("collisions/ep", "collisions_per_episode", "{:.3f}"),
    ("borders/ep", "border_crossings_per_episode", "{:.3f}"),
    ("coverage", "coverage", "{:.3f}"),
    ("path length", "mean_path_length", "{:.1f}"),
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from sitl_bridge.commands.policy_options import add_policy_meta_argument

    parser.add_argument("--scenario", required=True, help="a shipped scenario name or a path to a .toml file")
    parser.add_argument("--policy", action="append", dest="policies", metavar="NAME_OR_PATH",
                        help="a baseline, a shipped policy name, a .npz file, an .onnx model or "
                        "python:package.module:factory; repeat to compare "
                        "(default: every baseline)")
    add_policy_meta_argument(parser)
    parser.add_argument("--episodes", type=int, default=100, help="episodes per policy (default 100)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the episodes (default 0)")
    parser.add_argument("--n-envs", type=int, default=64, help="worlds stepped together (default 64); "
                        "part of the episode identity with --seed")
    parser.add_argument("--uavs", type=int, metavar="N",
                        help="fly a team of N instead of the scenario's own: N starts spread evenly "
                        "along its starting row (its first start's y and z); a policy built for "
                        "one team size is refused, a team-size-independent one (--memory gru) flies")
    parser.add_argument("--mode", choices=("recommended", "greedy", "sampled"), default="recommended",
                        help="trained policies: most probable action, seeded sampling, or (the default) "
                        "the mode each policy's artifact recommends from its own evaluation (greedy for "
                        "an artifact that records none and for the baselines)")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    parser.add_argument("--csv", metavar="FILE", help="also write one row per episode per policy to FILE")
    from sitl_bridge.commands.ray_options import add_ray_arguments

    add_ray_arguments(parser, what="run the batches of episodes on workers")


def format_cell(summary: dict[str, Any], key: str, fmt: str) -> str:
    """One table cell; '-' for a missing statistic (e.g. steps when nothing succeeded)."""
    if key.startswith("success_ci95_"):
        value = summary["success_ci95"][0 if key.endswith("low") else 1]
    else:
        value = summary.get(key)
    return "-" if value is None else fmt.format(value)


def render_table(scenario: str, seed: int, n_envs: int, results: list[tuple[str, dict[str, Any]]]) -> str:
    """The readable table: a title line, a header and one row per policy."""
    headers = ["policy"] + [h for h, _, _ in TABLE_COLUMNS]
    rows = [[name] + [format_cell(s, key, fmt) for _, key, fmt in TABLE_COLUMNS] for name, s in results]
    widths = [max(len(r[i]) for r in [headers, *rows]) for i in range(len(headers))]
    line = lambda cells: "  ".join(c.ljust(w) if i == 0 else c.rjust(w)  # noqa: E731
                                   for i, (c, w) in enumerate(zip(cells, widths, strict=True)))
    title = (f"scenario {scenario}, seed {seed}, n_envs {n_envs}: paired episodes; "
             "steps over successful episodes")
    return "\n".join([title, line(headers), line(["-" * w for w in widths])] + [line(r) for r in rows])


def _local_evaluation() -> Callable[..., Any]:
    from policy.evaluate import evaluate

    return evaluate


def _ray_evaluation(stack: contextlib.ExitStack, args: argparse.Namespace) -> Callable[..., Any]:
    """:func:`policy.ray_eval.evaluate_on_ray` on the cluster ``--ray`` names (connected and checked
    now, before any episode; disconnected when ``stack`` closes)."""
    from policy.ray_eval import evaluate_on_ray
    from sitl_bridge.commands.ray_options import ray_cluster

    cluster = stack.enter_context(ray_cluster(args.ray, args.ray_workers))
    workers = args.ray_workers if args.ray_workers is not None else cluster.cpus
    return functools.partial(evaluate_on_ray, workers=workers)


class Progress:
    """A carriage-return progress line on a terminal's stderr; log lines otherwise."""

    def __init__(self, label: str, stream: TextIO | None = None) -> None:
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())

    def __call__(self, done: int, total: int) -> None:
        if self.tty:
            end = "\n" if done >= total else ""
            self.stream.write(f"\r{self.label}: {done}/{total} episodes{end}")
            self.stream.flush()
        else:
            log.info("%s: %d/%d episodes", self.label, done, total)


def run(args: argparse.Namespace) -> int:
    from policy.baselines import BASELINE_NAMES
    from policy.controllers import resolve_deployment
    from policy.evaluate import write_episodes_csv
    from policy.runtime.loading import policy_kind
    from sim.scenario import load_scenario
    from sitl_bridge.commands.policy_options import policy_meta_from_args

    if args.episodes < 1:
        raise ValueError(f"--episodes must be >= 1, got {args.episodes}")
    if args.n_envs < 1:
        raise ValueError(f"--n-envs must be >= 1, got {args.n_envs}")
    if args.ray_workers is not None and args.ray is None:
        raise ValueError("--ray-workers needs --ray")
    names = args.policies or list(BASELINE_NAMES)
    if len(set(names)) != len(names):
        raise ValueError(f"--policy given twice: {names}")
    meta = policy_meta_from_args(args)
    onnx_names = [name for name in names if policy_kind(name) == "onnx"]
    if meta and not onnx_names:
        raise ValueError(f"--policy-meta applies to .onnx models only, and no --policy is one ({names})")
    if args.uavs is not None and args.uavs < 1:
        raise ValueError(f"--uavs must be >= 1, got {args.uavs}")
    scenario = load_scenario(args.scenario, n_uav=args.uavs)
    resolved = {name: resolve_deployment(name, scenario, args.seed, args.mode, meta if name in onnx_names else None)
                for name in names}  # every policy loaded and checked once, before the first episode
    modes = {name: mode for name, (mode, _) in resolved.items()}
    factories = [(name, factory) for name, (_, factory) in resolved.items()]
    with contextlib.ExitStack() as stack:
        evaluate = _local_evaluation() if args.ray is None else _ray_evaluation(stack, args)
        results = [evaluate(scenario, factory, args.episodes, args.seed, n_envs=args.n_envs, policy_name=name,
                            progress=Progress(f"eval {name} on {scenario.name}"))
                   for name, factory in factories]
    if args.csv:
        log.info("wrote %s", write_episodes_csv(args.csv, results))
    n_envs = results[0].n_envs
    if args.json:
        first = results[0]
        out: dict[str, Any] = {"scenario": scenario.name, "policy": first.policy, "seed": args.seed,
                               "n_envs": n_envs, "mode": modes[first.policy], **first.summary}
        if len(results) > 1:
            out["policies"] = {r.policy: r.summary for r in results}
            out["modes"] = modes
        print(json.dumps(out, indent=2))  # noqa: T201
    else:
        print(render_table(scenario.name, args.seed, n_envs,  # noqa: T201
                           [(r.policy, {**r.summary, "mode": modes[r.policy]}) for r in results]))
    return 0
