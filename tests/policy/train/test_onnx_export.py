"""``swarmsearch export --format onnx``: the exported model's outputs equal the numpy runtime's
within 1e-5 on random observations (memoryless: shared with agent index, per-agent, continuous)
and on random sequences (recurrent, state in and out), and the model flies as an OnnxPolicy."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from policy.runtime.artifact import save_artifact
from policy.runtime.numpy_runtime import NumpyPolicy, PolicyRuntime
from policy.train.network import NetworkSpec, PolicyNet, export_arrays
from policy.train.onnx_export import export_onnx, max_export_error
from policy.train.recurrent import RecurrentPolicyNet, export_recurrent_arrays, recurrent_spec
from sitl_bridge.cli import main

pytest.importorskip("onnxruntime")
pytest.importorskip("onnx")
from policy.runtime.onnx_policy import OnnxPolicy

AXIS7 = {"name": "axis6+hover", "n": 7, "directions": None}
TOLERANCE = 1e-5


def _artifact(tmp_path, spec: NetworkSpec, weights: dict, seed: int = 0) -> PolicyRuntime:
    rng = np.random.default_rng(seed)
    action_set = AXIS7 if spec.n_actions is not None else {"name": "continuous", "n": None}
    path = save_artifact(tmp_path / "p.npz", spec=spec, weights=weights, obs_mean=rng.normal(0, 0.3, spec.obs_dim),
                         obs_std=rng.uniform(0.5, 2.0, spec.obs_dim), obs_clip=5.0, layout_version=3,
                         obs_names=None, action_set=action_set, scenario_name="paper", scenario_sha256="0" * 64,
                         training={"seed": seed})
    return PolicyRuntime.from_file(path, layout_version=3)


def _mlp(tmp_path, **spec_args) -> PolicyRuntime:
    spec = NetworkSpec(obs_dim=41, n_agents=3, hidden=(32, 32), **spec_args)
    torch.manual_seed(0)
    net = PolicyNet(spec)
    with torch.no_grad():  # output weights far from the 0.01 init, so the comparison means something
        for w in net.body.weights:
            w.normal_(0.0, 0.5)
    return _artifact(tmp_path, spec, export_arrays(net))


@pytest.mark.parametrize("spec_args", [
    {"n_actions": 7},                                    # shared, one-hot agent index
    {"n_actions": 7, "per_agent": True},                 # one network per UAV
    {"n_actions": 7, "agent_index": False, "activation": "relu"},  # shared, obs only
    {"n_actions": None, "per_agent": True},              # continuous, per-UAV log_std
], ids=["shared", "per-agent", "obs-only", "continuous"])
def test_exported_memoryless_model_equals_the_numpy_runtime(tmp_path, spec_args) -> None:
    runtime = _mlp(tmp_path, **spec_args)
    model = OnnxPolicy(export_onnx(runtime, tmp_path / "m.onnx"))
    assert model.contract == dataclasses.replace(runtime.contract, source="onnx")
    assert max_export_error(runtime, model, n_samples=300, seed=1) <= TOLERANCE
    if spec_args["n_actions"] is not None:  # the chosen actions agree too, greedy and sampled
        reference, rng = NumpyPolicy(runtime), np.random.default_rng(2)
        for _ in range(50):
            obs, agent = rng.normal(0, 2, 41).astype(np.float32), int(rng.integers(3))
            want = reference.act(obs, reference.initial_state(), agent_index=agent)[0]
            assert int(model.act(obs, model.initial_state(), agent_index=agent)[0]) == int(want)
            seed = int(rng.integers(1 << 30))
            assert int(model.act(obs, model.initial_state(), agent_index=agent, greedy=False,
                                 rng=np.random.default_rng(seed))[0]) == int(reference.act(
                obs, reference.initial_state(), agent_index=agent, greedy=False, rng=np.random.default_rng(seed))[0])


@pytest.mark.parametrize("n_actions", [7, None], ids=["discrete", "continuous"])
def test_exported_recurrent_model_equals_the_numpy_runtime_over_sequences(tmp_path, n_actions) -> None:
    spec = recurrent_spec(obs_dim=37, n_agents=4, n_actions=n_actions, hidden=(32, 24), peer_offset=9,
                          peer_slots=3, peer_features=8, memory_dim=20)
    torch.manual_seed(0)
    net = RecurrentPolicyNet(spec)
    with torch.no_grad():
        net.head.weight.normal_(0.0, 0.5)
    runtime = _artifact(tmp_path, spec, export_recurrent_arrays(net))
    model = OnnxPolicy(export_onnx(runtime, tmp_path / "r.onnx"))
    assert model.contract.state_dim == 20 and model.contract.n_agents is None
    assert max_export_error(runtime, model, n_samples=240, seed=3, sequence_length=12) <= TOLERANCE
    reference, rng = NumpyPolicy(runtime), np.random.default_rng(4)
    s_ref, s_onnx = reference.initial_state(), model.initial_state()
    for _ in range(10):  # the state carried through act() agrees step after step
        obs = rng.normal(0, 2, 37).astype(np.float32)
        a_ref, s_ref = reference.act(obs, s_ref, agent_index=0)
        a_onnx, s_onnx = model.act(obs, s_onnx, agent_index=0)
        np.testing.assert_allclose(s_onnx, s_ref, atol=TOLERANCE)
        np.testing.assert_allclose(np.asarray(a_onnx, np.float64), np.asarray(a_ref, np.float64), atol=1e-4)


def test_export_command_writes_a_model_that_fits_the_scenario(tmp_path, capsys) -> None:
    out = tmp_path / "paper.onnx"
    assert main(["export", "--policy", "paper", "--format", "onnx", "--out", str(out), "--check-samples", "64"]) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    from policy.runtime.loading import load_deployable_policy
    from sim.scenario import load_scenario

    policy = load_deployable_policy(str(out), load_scenario("paper"))
    assert policy.contract.n_agents == 4 and policy.contract.source == "onnx"
    assert main(["export", "--policy", str(tmp_path / "absent.npz"), "--out", str(tmp_path / "x.onnx")]) == 2


def test_eval_flies_the_exported_model_on_the_same_episodes_as_the_npz(tmp_path) -> None:
    from policy.controllers import resolve_controller
    from policy.evaluate import evaluate
    from sim.scenario import load_scenario

    scenario = load_scenario("paper")
    export_onnx(PolicyRuntime.from_file("paper"), tmp_path / "paper.onnx")
    names = ("paper", str(tmp_path / "paper.onnx"))
    summaries = [evaluate(scenario, resolve_controller(name, scenario, seed=0), 4, 0, n_envs=4).summary
                 for name in names]
    assert summaries[0]["success_rate"] == 1.0
    assert summaries[0] == summaries[1]
