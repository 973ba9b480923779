"""Bad input to ``--ray`` and ``--device``: one clear line on stderr and exit 2, before any work
starts (no run folder). None of these needs a Ray cluster; ``--ray-workers`` above the cluster's
CPUs does, and is in test_ray_eval.py beside its fixture."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import pytest

from sitl_bridge.cli import main
from tests.harness.ports import LOOPBACK, free_tcp_port

#: Python started so that ``import ray`` fails as it does where Ray is not installed: ``None`` in
#: sys.modules is how Python itself marks a module that must not import (ImportError).
_WITHOUT_RAY = """
import sys
sys.modules["ray"] = None
from sitl_bridge.cli import main
sys.exit(main(sys.argv[1:]))
"""


def _error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


@pytest.mark.parametrize("command", ["train", "eval"])
def test_ray_not_installed_is_one_line_and_exit_2(tmp_path, tiny_scenario_path, command):
    out = tmp_path / "run"
    args = (["train", "--scenario", str(tiny_scenario_path), "--out", str(out), "--no-progress", "--ray"]
            if command == "train" else ["eval", "--scenario", "paper", "--policy", "random", "--ray"])
    done = subprocess.run([sys.executable, "-c", _WITHOUT_RAY, *args], check=False, capture_output=True, text=True,
                          timeout=240, env=os.environ)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, lines
    assert "--ray needs Ray, which is not installed" in lines[0] and "swarmsearch[ray]" in lines[0]
    assert not out.exists()


def test_unreachable_address_is_refused_at_once(tmp_path, tiny_cli_args, capsys):
    pytest.importorskip("ray", reason="Ray is not installed (pip install 'swarmsearch[ray]')")
    port = free_tcp_port()  # nothing listens there: the connection is refused
    start = time.monotonic()
    code = main([*tiny_cli_args, "--ray", f"{LOOPBACK}:{port}"])
    assert code == 2
    line = _error_line(capsys)
    assert f"--ray {LOOPBACK}:{port}: no Ray cluster answers there" in line and "ray start --head" in line
    assert time.monotonic() - start < 60  # Ray itself would wait minutes
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize(("extra", "message"), [
    (["--ray", "nowhere"], "--ray nowhere: not a cluster address"),
    (["--ray-workers", "2"], "--ray-workers needs --ray"),
    (["--ray", "--ray-workers", "0"], "--ray-workers must be >= 1, got 0"),
    (["--ray", "--algo", "paper"], "--ray trains --algo ppo only, not --algo paper"),
    (["--device", "gpu"], "--device must be one of auto, cpu, cuda (or cuda:N), got 'gpu'"),
])
def test_bad_ray_and_device_options_are_one_line_and_exit_2(tmp_path, tiny_cli_args, capsys, extra, message):
    if "--ray" in extra and "nowhere" in extra:
        pytest.importorskip("ray", reason="Ray is not installed (pip install 'swarmsearch[ray]')")
    args = [*tiny_cli_args, *extra]
    if "--algo" in extra:  # the paper's algorithm takes no ppo options
        args = [a for a in args if a not in ("--n-steps", "8")]
    assert main(args) == 2
    assert message in _error_line(capsys)
    assert not (tmp_path / "run").exists()


def test_eval_ray_workers_without_ray_is_refused(capsys):
    assert main(["eval", "--scenario", "paper", "--policy", "random", "--ray-workers", "2"]) == 2
    assert "--ray-workers needs --ray" in _error_line(capsys)


def test_cuda_asked_for_where_there_is_none_is_refused(tmp_path, tiny_cli_args, capsys):
    import torch

    if torch.cuda.is_available():
        pytest.skip("a CUDA device is present: the refusal cannot happen here")
    for device in ("cuda", "cuda:0"):
        assert main([*tiny_cli_args, "--device", device]) == 2
        line = _error_line(capsys)
        assert f"--device {device}: torch sees no CUDA device here" in line
    assert not (tmp_path / "run").exists()


def test_cpu_device_is_recorded_and_auto_resolves_to_what_torch_sees(tmp_path, tiny_cli_args, capsys):
    import torch

    assert main([*tiny_cli_args, "--device", "cpu"]) == 0
    assert json.loads((tmp_path / "run" / "run.json").read_text())["device"] == "cpu"
    capsys.readouterr()
    args = [a if a != str(tmp_path / "run") else str(tmp_path / "auto") for a in tiny_cli_args]
    assert main([*args, "--device", "auto"]) == 0
    expected = "cuda" if torch.cuda.is_available() else "cpu"
    assert json.loads((tmp_path / "auto" / "run.json").read_text())["device"].startswith(expected)
