"""Train a shared-parameter PPO policy with Stable-Baselines3, export it to ONNX, fly it.

    python examples/train_sb3_onnx.py --timesteps 300000 --out runs/sb3

Every UAV of every world is one sub-env of SearchVectorEnv (sim/gymnasium_env.py), so one
network learns for all UAVs; policy/sb3_bridge.py adapts it to SB3 and writes the ONNX model
with the policy contract. The model then flies with `swarmsearch swarm --policy model.onnx`.
"""

import argparse
import subprocess
import sys
from pathlib import Path

from stable_baselines3 import PPO

from policy.sb3_bridge import SB3VecEnv, export_sb3_policy
from sim.gymnasium_env import SearchVectorEnv

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--scenario", default="paper")
parser.add_argument("--timesteps", type=int, default=300_000, help="UAV-steps of training")
parser.add_argument("--seed", type=int, default=0)
parser.add_argument("--out", type=Path, default=Path("runs/sb3"))
parser.add_argument("--vehicles", type=int, default=None, help="UAVs to fly (default: the scenario's)")
args = parser.parse_args()

venv = SearchVectorEnv(args.scenario, n_worlds=8, seed=args.seed)
model = PPO("MlpPolicy", SB3VecEnv(venv), n_steps=64, batch_size=512, seed=args.seed, device="cpu", verbose=0)
model.learn(total_timesteps=args.timesteps)
onnx_path = export_sb3_policy(model, venv.scenario, args.out / "policy.onnx")
print(f"exported {onnx_path}")  # noqa: T201 - the example's output
fly = [sys.executable, "-m", "sitl_bridge", "swarm", "--scenario", args.scenario, "--policy", str(onnx_path),
       "--speed", "4", "--seed", str(args.seed), "--no-plots", "--out", str(args.out / "swarm")]
done = subprocess.run(fly + (["--vehicles", str(args.vehicles)] if args.vehicles else []), check=False)
print(f"swarm exit {done.returncode} (0: every target found); report in {args.out / 'swarm' / 'report.json'}")  # noqa: T201
sys.exit(0 if done.returncode in (0, 1) else done.returncode)
