"""``swarmsearch bench env --json``: the shape of the result (keys and types, not speed)."""

from __future__ import annotations

import json

import pytest

from sitl_bridge.cli import main


def test_bench_env_json_has_the_figures_and_the_machine(capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["bench", "env", "--scenario", "paper", "--n-envs", "2,3", "--seconds", "0.01",
               "--repeats", "2", "--json"])
    assert rc == 0
    result = json.loads(capsys.readouterr().out)
    assert result["scenario"] == "paper" and result["n_uav"] == 4
    rates = result["uav_steps_per_s"]
    assert sorted(rates) == ["2", "3"], "one figure per requested number of envs, keyed by its string"
    assert all(isinstance(v, float) and v > 0 for v in rates.values())
    assert isinstance(result["single_env_step_us"], float) and result["single_env_step_us"] > 0
    assert sorted(result["cpu_uav_steps_per_s"]) == ["2", "3"] and result["single_env_cpu_step_us"] >= 0
    # The default backend (compiled when numba imports), with the numpy reference's figure beside it.
    assert result["backend"] in ("compiled", "numpy") and sorted(result["backends"]) == ["2", "3"]
    assert result["single_env_step_us_numpy"] > 0 and result["single_env_cpu_step_us_numpy"] >= 0
    assert result["first_step_s"] > 0
    # Every repeat covers whole episodes, so auto-resets are timed.
    assert all(steps % 150 == 0 and steps >= 150 for steps in result["steps_timed"].values())
    machine = result["machine"]
    assert isinstance(machine["cpu_model"], str) and machine["cpu_model"]
    assert isinstance(machine["cores"], int) and machine["cores"] >= 1
    assert isinstance(machine["numpy"], str)
    assert machine["blas_threads"] is None or machine["blas_threads"] >= 1


def test_bench_env_table_and_bad_counts(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "env", "--n-envs", "1", "--seconds", "0.01", "--repeats", "1"]) == 0
    assert "single env" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["bench", "env", "--n-envs", "0,x"])
    assert "--n-envs" in capsys.readouterr().err


def test_bench_env_numpy_backend_reports_one_single_env_figure(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "env", "--n-envs", "1", "--seconds", "0.01", "--repeats", "1", "--backend", "numpy",
                 "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["backend"] == "numpy" and result["backends"] == {"1": "numpy"}
    assert result["single_env_step_us_numpy"] == result["single_env_step_us"]
