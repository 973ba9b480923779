"""The Ray tests' fixture: a real local Ray instance of 2 CPUs, started once per test module and
shut down after it (no mock of Ray). The tests that need no cluster do not use it."""

from __future__ import annotations

import logging
from collections.abc import Iterator

import pytest


@pytest.fixture(scope="module")
def ray_local() -> Iterator[str]:
    """A local Ray instance (num_cpus=2) for this module; yields its address (HOST:PORT) for
    commands started as other processes to join."""
    ray = pytest.importorskip("ray", reason="Ray is not installed (pip install 'swarmsearch[ray]')")
    if ray.is_initialized():  # a module before this one left it running: a bug there, not here
        ray.shutdown()
    ray.init(num_cpus=2, include_dashboard=False, logging_level=logging.WARNING, log_to_driver=False)
    try:
        yield ray.get_runtime_context().gcs_address
    finally:
        ray.shutdown()


@pytest.fixture
def tiny_cli_args(tiny_scenario_path, tmp_path) -> list[str]:
    """``swarmsearch train`` options for a short run on the tiny scenario into tmp_path/run."""
    return ["train", "--scenario", str(tiny_scenario_path), "--out", str(tmp_path / "run"), "--no-progress",
            "--n-envs", "4", "--n-steps", "8", "--hidden", "16", "--uav-steps", "64", "--eval-episodes", "0"]
