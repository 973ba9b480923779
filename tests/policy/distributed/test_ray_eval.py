"""``swarmsearch eval --ray`` (policy.ray_eval) on a real local Ray instance of 2 CPUs: the same
figures, bit for bit, as the local evaluation on the same seeds, whatever the worker count, also
when a worker dies mid-evaluation; ``--ray-workers`` above the cluster's CPUs is refused.

Slow: the cluster takes 10-20 s to start, each evaluation's workers as long on a loaded machine."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from policy.baselines import get_baseline
from policy.evaluate import evaluate
from sim.env import SearchEnv
from sim.scenario import load_scenario
from sitl_bridge.cli import main

pytestmark = pytest.mark.slow

#: three kinds of controller: random draws (the random baseline), a deterministic plan (lawnmower)
#: and a trained policy's sampled actions
EVAL_ARGS = ["eval", "--scenario", "paper", "--policy", "random", "--policy", "lawnmower", "--policy", "paper",
             "--mode", "sampled", "--episodes", "23", "--n-envs", "4", "--seed", "3", "--json"]


def _eval_json(capsys, args: list[str]) -> dict:
    capsys.readouterr()
    assert main(args) == 0
    return json.loads(capsys.readouterr().out)


def test_ray_and_local_evaluation_give_identical_metrics(tmp_path, capsys, ray_local):
    local = _eval_json(capsys, [*EVAL_ARGS, "--csv", str(tmp_path / "local.csv")])
    on_ray = _eval_json(capsys, [*EVAL_ARGS, "--csv", str(tmp_path / "ray.csv"), "--ray", "--ray-workers", "2"])
    assert on_ray == local
    assert (tmp_path / "ray.csv").read_text() == (tmp_path / "local.csv").read_text()
    assert set(local["policies"]) == {"random", "lawnmower", "paper"} and local["episodes"] == 23
    one_worker = _eval_json(capsys, [*EVAL_ARGS, "--ray", "--ray-workers", "1"])
    assert one_worker == local


class _CrashOnce:
    """Lawnmower that kills its own process at its third reset, once per marker file: a worker dying
    mid-evaluation, for real (SIGKILL), which Ray restarts."""

    def __init__(self, marker: str) -> None:
        self.inner = get_baseline("lawnmower", load_scenario("paper"))
        self.marker = Path(marker)
        self.resets = 0

    def reset(self, env: SearchEnv) -> None:
        self.resets += 1
        if self.resets == 3 and not self.marker.exists():
            self.marker.write_text(str(os.getpid()))
            os.kill(os.getpid(), signal.SIGKILL)
        self.inner.reset(env)

    def act(self, env: SearchEnv, obs: np.ndarray) -> np.ndarray:
        return self.inner.act(env, obs)


def test_a_worker_that_dies_mid_evaluation_changes_nothing(tmp_path, ray_local):
    import ray.cloudpickle

    from policy.ray_eval import evaluate_on_ray

    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])  # workers need not import the tests
    scenario = load_scenario("paper")
    marker = tmp_path / "crashed"
    local = evaluate(scenario, lambda: get_baseline("lawnmower", scenario), 24, 5, n_envs=4)
    on_ray = evaluate_on_ray(scenario, lambda: _CrashOnce(str(marker)), 24, 5, workers=2, n_envs=4)
    assert marker.exists()  # a worker did die
    assert on_ray.summary == local.summary
    for key, values in local.per_episode.items():
        np.testing.assert_array_equal(on_ray.per_episode[key], values, err_msg=key)


@pytest.mark.parametrize("command", ["train", "eval"])
def test_more_workers_than_the_clusters_cpus_is_refused(tmp_path, capsys, tiny_cli_args, ray_local, command):
    args = tiny_cli_args if command == "train" else ["eval", "--scenario", "paper", "--policy", "random"]
    assert main([*args, "--ray", "--ray-workers", "3"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--ray-workers 3 is more than the 2 CPUs of the Ray cluster" in err[0], err
    assert not (tmp_path / "run").exists()


def test_fewer_worlds_than_workers_is_refused(tmp_path, capsys, tiny_cli_args, ray_local):
    args = [a if a != "4" else "1" for a in tiny_cli_args]  # --n-envs 1
    assert main([*args, "--ray", "--ray-workers", "2"]) == 2
    assert "--n-envs 1 is fewer than --ray-workers 2" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def _swarmsearch(*args: str) -> subprocess.CompletedProcess:
    command = [sys.executable, "-c", "import sys; from sitl_bridge.cli import main; sys.exit(main(sys.argv[1:]))"]
    return subprocess.run([*command, *args], check=False, capture_output=True, text=True, timeout=600,
                          env=os.environ)


def test_a_command_joins_a_running_cluster_by_its_address(capsys, ray_local):
    local = _eval_json(capsys, EVAL_ARGS)
    done = _swarmsearch(*EVAL_ARGS, "--ray", ray_local, "--ray-workers", "2")
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout) == local
