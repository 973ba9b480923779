"""The deployed processes pin their own BLAS/OpenMP pools to one thread (issue 15)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

from tests.harness.swarm_harness import REPO

_REPORT = ("import json, sys; from sitl_bridge.agent.thread_pools import blas_thread_counts; "
           "print(json.dumps(blas_thread_counts()))")


def _counts(code: str, env: dict[str, str]) -> dict[str, int]:
    out = subprocess.run([sys.executable, "-c", code], env=env, cwd=REPO, capture_output=True, text=True,
                         timeout=60, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_pinning_after_numpy_loaded_sets_every_loaded_pool_to_one_thread() -> None:
    env = {k: v for k, v in os.environ.items() if not k.endswith("_NUM_THREADS")}
    env["OPENBLAS_NUM_THREADS"] = "2"  # the user's shell asks for more: the agent decides
    before = _counts("import numpy; " + _REPORT, env)
    after = _counts("import numpy; from sitl_bridge.agent.thread_pools import pin_single_thread; "
                    "pin_single_thread(); " + _REPORT, env)
    assert before and set(before.values()) == {2}  # the control: the library was found and read
    assert after.keys() == before.keys() and set(after.values()) == {1}


def test_the_agent_command_pins_before_the_parser_loads_numpy() -> None:
    env = {k: v for k, v in os.environ.items() if not k.endswith("_NUM_THREADS")}
    env["OPENBLAS_NUM_THREADS"] = "2"
    code = ("import sys, json; from sitl_bridge.cli import main, SINGLE_THREADED_COMMANDS; "
            "import os; rc = main(['agent', '--uav', '99', '--scenario', 'paper']); "
            "from sitl_bridge.agent.thread_pools import blas_thread_counts; "
            "print(json.dumps({'rc': rc, 'env': os.environ['OPENBLAS_NUM_THREADS'], 'pools': blas_thread_counts()}))")
    out = subprocess.run([sys.executable, "-c", code], env=env, cwd=REPO, capture_output=True, text=True,
                         timeout=60, check=True)
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["rc"] == 2 and "--uav 99" in out.stderr  # it refused the UAV, after pinning
    assert result["env"] == "1"
    assert result["pools"] and set(result["pools"].values()) == {1}
