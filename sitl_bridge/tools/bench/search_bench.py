"""``swarmsearch bench search``: every policy and baseline side by side, world by world (issue 13).

For each scenario of ``--scenario``, each team size of ``--uavs`` (default: the scenario's own)
and each seed of ``--seeds``, every ``--policy`` flies the same ``--episodes`` paired, seeded
episodes (:func:`policy.evaluate.evaluate`, exactly what ``swarmsearch eval`` runs). A trained
policy acts in the mode its artifact recommends (its own greedy-vs-sampled evaluation) unless
``--mode`` says otherwise; baselines are deterministic or seed their own draws.

Results go to ``--out``: ``search.json`` (one row per scenario, team size, seed and policy: the
evaluation summary, or ``refused`` with the reason for a policy that cannot fly that team) and
``search.md`` (one table per scenario and team size: success per seed with its Wilson 95 %
interval, mean steps to find all over successful episodes and mean targets found, collisions per
episode). Both files are
rewritten atomically after every row, and a row already in ``search.json`` with the same episodes
and n_envs is not run again: an interrupted benchmark goes on where it stopped. A refused row is
run again (and replaced): the policy file it missed may be there now.
"""

from __future__ import annotations

import argparse
import json
import logging
from collections.abc import Iterable
from pathlib import Path
from typing import Any

HELP = "search figures: success and steps of every policy and baseline per world, seed and team size"
DESCRIPTION = """Evaluate policies and baselines on the same paired episodes, for several scenarios, seeds
and team sizes, and write search.json and search.md (the README's comparison tables).

examples:
  swarmsearch bench search --scenario evasive --policy lawnmower --policy evasive --seeds 0,1,2 \\
      --episodes 1000 --out results/search
  swarmsearch bench search --scenario large --uavs 4,8,16,32 --policy lawnmower \\
      --policy runs/large-gru/policy.npz --seeds 0 --episodes 200 --out results/team-sizes

A trained policy flies in the mode its artifact recommends (--mode overrides it). Rows already in
OUT/search.json (same scenario, team size, seed, policy, mode, episodes and n_envs) are kept (a
refused one is tried again), so
running the same command again after an interruption only runs what is missing."""

log = logging.getLogger(__name__)

#: the summary keys a row keeps (the rest of an evaluation summary stays in eval --json)
SUMMARY_KEYS = ("episodes", "success_rate", "success_ci95", "mean_steps_to_find_all", "p95_steps_to_find_all",
                "collisions_per_episode", "mean_targets_found", "coverage")


def _int_list(option: str) -> Any:
    def parse(text: str) -> list[int]:
        try:
            values = [int(part) for part in text.split(",") if part.strip()]
        except ValueError:
            raise argparse.ArgumentTypeError(f"{option} {text!r}: give integers separated by commas") from None
        if not values:
            raise argparse.ArgumentTypeError(f"{option} {text!r}: give at least one integer")
        return values
    return parse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", action="append", dest="scenarios", required=True, metavar="SCENARIO",
                        help="a shipped scenario name or .toml path; repeat for several worlds")
    parser.add_argument("--policy", action="append", dest="policies", metavar="NAME_OR_PATH",
                        help="a baseline, shipped policy, .npz, .onnx or python:module:factory; repeat "
                        "(default: every baseline)")
    parser.add_argument("--seeds", type=_int_list("--seeds"), default=[0],
                        help="episode seeds, comma separated (default 0)")
    parser.add_argument("--uavs", type=_int_list("--uavs"), default=None,
                        help="team sizes, comma separated (default: the scenario's own team); see eval --uavs")
    parser.add_argument("--episodes", type=int, default=1000, help="episodes per policy and seed (default 1000)")
    parser.add_argument("--n-envs", type=int, default=64, help="worlds stepped together (default 64)")
    parser.add_argument("--mode", choices=("recommended", "greedy", "sampled"), default="recommended",
                        help="trained policies' mode (default: the one their artifact recommends)")
    parser.add_argument("--out", required=True, type=Path, help="folder for search.json and search.md (created)")


def row_key(row: dict[str, Any]) -> tuple:
    """What identifies a row: the same key means the same episodes flown by the same policy."""
    return (row["scenario"], row["uavs"], row["seed"], row["policy"], row["mode"], row["episodes"], row["n_envs"])


def _load_rows(path: Path) -> list[dict[str, Any]]:
    if not path.exists():
        return []
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        rows = data["rows"]
        if not isinstance(rows, list):
            raise TypeError("rows is not a list")
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"{path}: not a search benchmark file this command wrote ({exc}); move it away "
                         "or give another --out") from exc
    return rows


def _cell(row: dict[str, Any]) -> str:
    if "refused" in row:
        return "n/a"
    s = row["summary"]
    low, high = s["success_ci95"]
    steps = s["mean_steps_to_find_all"]
    steps_text = "-" if steps is None else f"{steps:.1f}"
    found = s.get("mean_targets_found")
    found_text = "" if found is None else f", {found:.2f} targets"
    return f"{s['success_rate']:.1%} ({low:.1%}-{high:.1%}), {steps_text} steps{found_text}"


def render_markdown(rows: Iterable[dict[str, Any]]) -> str:
    """One table per (scenario, team size): a row per policy, a column per seed
    ("success (Wilson 95 %), mean steps, mean targets found"), then collisions per episode over
    every seed."""
    rows = list(rows)
    out = ["# Search benchmark", "",
           "Success with its Wilson 95 % interval, mean steps to find every target (over successful "
           "episodes) and mean targets found per episode, per seed; collisions per episode over all "
           "seeds. Paired episodes: every policy of a table meets the same worlds.", ""]
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for row in rows:
        groups.setdefault((row["scenario"], row["uavs"], row["episodes"], row["n_envs"]), []).append(row)
    for (scenario, uavs, episodes, n_envs), group in groups.items():
        seeds = sorted({r["seed"] for r in group})
        out += [f"## {scenario}, {uavs} UAVs ({episodes} episodes per seed, n_envs {n_envs})", "",
                "| policy | mode | " + " | ".join(f"seed {s}" for s in seeds) + " | collisions / ep. |",
                "|---|---|" + "---|" * len(seeds) + "---|"]
        policies: dict[tuple[str, str], dict[int, dict[str, Any]]] = {}
        for r in group:
            policies.setdefault((r["policy"], r["mode"]), {})[r["seed"]] = r
        refusals = []
        for (policy, mode), by_seed in policies.items():
            cells = [_cell(by_seed[s]) if s in by_seed else "" for s in seeds]
            flown = [r["summary"] for r in by_seed.values() if "summary" in r]
            collisions = f"{sum(s['collisions_per_episode'] for s in flown) / len(flown):.3f}" if flown else "-"
            out.append(f"| {policy} | {mode} | " + " | ".join(cells) + f" | {collisions} |")
            refusals += sorted({f"- n/a, {policy}: {r['refused']}" for r in by_seed.values() if "refused" in r})
        out += ["", *refusals, ""] if refusals else [""]
    return "\n".join(out)


def _write(out: Path, rows: list[dict[str, Any]]) -> None:
    from policy.atomic import atomic_write

    atomic_write(out / "search.json", lambda f: f.write(json.dumps({"rows": rows}, indent=2).encode()))
    atomic_write(out / "search.md", lambda f: f.write(render_markdown(rows).encode()))


def run(args: argparse.Namespace) -> int:
    from policy.baselines import BASELINE_NAMES
    from policy.controllers import resolve_deployment
    from policy.evaluate import evaluate
    from sim.scenario import load_scenario
    from sitl_bridge.commands.evaluate import Progress

    if args.episodes < 1 or args.n_envs < 1:
        raise ValueError(f"--episodes and --n-envs must be >= 1, got {args.episodes} and {args.n_envs}")
    policies = args.policies or list(BASELINE_NAMES)
    if len(set(policies)) != len(policies):
        raise ValueError(f"--policy given twice: {policies}")
    plan = []
    for name in args.scenarios:  # every scenario and team size is checked before the first episode
        for uavs in args.uavs or [None]:
            plan.append((load_scenario(name, n_uav=uavs), uavs))
    # a refused row (a policy file not there yet, a team size it was not built for) is tried again
    rows = _load_rows(args.out / "search.json")
    done = {row_key(r) for r in rows if "refused" not in r}
    for scenario, uavs in plan:
        team = uavs if uavs is not None else scenario.n_uav
        for seed in args.seeds:
            for policy in policies:
                try:
                    mode, factory = resolve_deployment(policy, scenario, seed, args.mode)
                    refusal = None
                except ValueError as exc:  # e.g. a policy built for another team size
                    mode, refusal = (args.mode if args.mode != "recommended" else "greedy"), str(exc)
                row: dict[str, Any] = {"scenario": scenario.name, "uavs": team, "seed": seed, "policy": policy,
                                       "mode": mode, "episodes": args.episodes, "n_envs": args.n_envs}
                if row_key(row) in done:
                    log.info("kept %s on %s (%d UAVs), seed %d: already in %s", policy, scenario.name, team, seed,
                             args.out / "search.json")
                    continue
                if refusal is not None:
                    log.warning("%s cannot fly %s with %d UAVs: %s", policy, scenario.name, team, refusal)
                    row["refused"] = refusal
                else:
                    result = evaluate(scenario, factory, args.episodes, seed, n_envs=args.n_envs, policy_name=policy,
                                      progress=Progress(f"{policy} ({mode}) on {scenario.name}, seed {seed}"))
                    row["summary"] = {k: result.summary.get(k) for k in SUMMARY_KEYS}
                rows = [r for r in rows if row_key(r) != row_key(row)] + [row]
                done.add(row_key(row))
                _write(args.out, rows)
    _write(args.out, rows)
    print(render_markdown(rows))  # noqa: T201
    log.info("wrote %s and %s", args.out / "search.json", args.out / "search.md")
    return 0
