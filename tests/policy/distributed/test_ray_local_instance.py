"""``--ray`` without an address: the command starts a Ray instance of its own on this machine, runs
on it, and stops it when done. Alone in its module so that no other Ray instance of the tests
competes with its start (Ray gives a new raylet 30 s to register).

Slow: a fresh interpreter, a fresh Ray instance and its workers."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import uuid

import psutil
import pytest

from sitl_bridge.cli import main
from tests.harness.waiting import wait_until

pytestmark = pytest.mark.slow

ARGS = ["eval", "--scenario", "paper", "--policy", "random", "--policy", "lawnmower", "--episodes", "8",
        "--n-envs", "4", "--seed", "3", "--json"]
#: the environment variable that marks every process the command starts (Ray's processes inherit it)
TAG = "SWARMSEARCH_TEST_RAY_TAG"


def _tagged(tag: str) -> list[int]:
    """Processes whose environment holds ``TAG=tag``."""
    pids = []
    for proc in psutil.process_iter():
        try:
            if proc.environ().get(TAG) == tag:
                pids.append(proc.pid)
        except (psutil.Error, OSError):
            continue
    return pids


def test_a_command_starts_and_stops_a_local_ray_instance(capsys):
    pytest.importorskip("ray", reason="Ray is not installed (pip install 'swarmsearch[ray]')")
    assert main(ARGS) == 0
    local = json.loads(capsys.readouterr().out)
    tag = uuid.uuid4().hex
    command = [sys.executable, "-c", "import sys; from sitl_bridge.cli import main; sys.exit(main(sys.argv[1:]))"]
    done = subprocess.run([*command, *ARGS, "--ray"], check=False, capture_output=True, text=True, timeout=600,
                          env={**os.environ, TAG: tag})
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout) == local
    wait_until(lambda: not _tagged(tag), timeout_s=60,
               what=lambda: f"the command's Ray processes to end: {_tagged(tag)}")
