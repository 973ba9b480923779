"""Evaluate a trained policy beside a scripted baseline on the same seeded episodes.

The shipped ``paper`` policy (``policy/artifacts/paper.npz``, torch-free numpy runtime; or
any .npz, or a baseline's name) and the lawnmower fly the same worlds (paired episodes: same
seed, same layouts and obstacle motion); one JSON line per controller gives its success rate
with the 95 % Wilson interval.

    python examples/evaluate_policy.py --scenario paper --policy paper --episodes 100
"""

import argparse
import json

from policy.controllers import resolve_controller
from policy.evaluate import evaluate
from sim.scenario import load_scenario

parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
parser.add_argument("--scenario", default="paper", help="shipped scenario name or .toml path")
parser.add_argument("--policy", default="paper", help="shipped policy name or .npz path")
parser.add_argument("--episodes", type=int, default=100)
parser.add_argument("--seed", type=int, default=0)
args = parser.parse_args()

scenario = load_scenario(args.scenario)
keys = ("episodes", "success_rate", "success_ci95", "mean_steps_to_find_all", "collisions_per_episode")
for name in (args.policy, "lawnmower"):  # a trained policy or a baseline: the same factory of controllers
    factory = resolve_controller(name, scenario, seed=args.seed)
    summary = evaluate(scenario, factory, args.episodes, args.seed, policy_name=name).summary
    print(json.dumps({"policy": name, **{key: summary[key] for key in keys}}))  # noqa: T201 - the example's output
