import subprocess
import sys

import numpy as np
import pytest
import torch

from policy.runtime.artifact import save_artifact
from policy.runtime.numpy_runtime import PolicyRuntime
from policy.train.network import NetworkSpec, PolicyNet, export_arrays

ACTION_SET = {"name": "axis6+hover", "n": 7, "directions": None}


def _make(tmp_path, spec: NetworkSpec, seed: int = 0, action_set=None):
    torch.manual_seed(seed)
    net = PolicyNet(spec)
    with torch.no_grad():  # larger output weights than the 0.01 init, so probabilities differ
        for w in net.body.weights:
            w.normal_(0.0, 0.5)
    rng = np.random.default_rng(seed)
    mean = rng.normal(0, 0.3, spec.obs_dim)
    std = rng.uniform(0.5, 2.0, spec.obs_dim)
    if action_set is None:
        action_set = ACTION_SET if spec.n_actions is not None else {"name": "continuous", "n": None}
    path = save_artifact(tmp_path / "p.npz", spec=spec, weights=export_arrays(net), obs_mean=mean, obs_std=std,
                         obs_clip=5.0, layout_version=1, obs_names=None, action_set=action_set,
                         scenario_name="paper", scenario_sha256="0" * 64, training={"seed": seed})
    return net, mean, std, PolicyRuntime.from_file(path, layout_version=1)


def _torch_probs(net, obs, mean, std):
    x = np.clip((obs.astype(np.float64) - mean) / std, -5, 5).astype(np.float32)
    with torch.no_grad():
        return torch.softmax(net(torch.from_numpy(x)), dim=-1).numpy()


@pytest.mark.parametrize("per_agent", [False, True])
def test_runtime_probabilities_equal_torch_on_random_observations(tmp_path, per_agent):
    spec = NetworkSpec(obs_dim=77, n_agents=4, n_actions=7, hidden=(64, 64), per_agent=per_agent)
    net, mean, std, rt = _make(tmp_path, spec)
    obs = np.random.default_rng(1).uniform(-3, 3, (256, 4, 77)).astype(np.float32)
    want = _torch_probs(net, obs, mean, std)
    got = rt.probabilities(obs)
    assert got.shape == (256, 4, 7)
    np.testing.assert_allclose(got, want, atol=1e-5)
    assert np.abs(want - 1 / 7).max() > 0.05        # the comparison is not between near-uniform outputs
    np.testing.assert_array_equal(rt.act(obs), want.argmax(-1))


def test_runtime_single_uav_matches_batched(tmp_path):
    spec = NetworkSpec(obs_dim=10, n_agents=3, n_actions=7, hidden=(16,), per_agent=True)
    _, _, _, rt = _make(tmp_path, spec)
    obs = np.random.default_rng(2).normal(size=(5, 3, 10))
    full = rt.probabilities(obs)
    for i in range(3):
        np.testing.assert_allclose(rt.probabilities(obs[:, i], agent_index=i), full[:, i], atol=1e-12)
        assert rt.act(obs[0, i], agent_index=i).shape == ()
    with pytest.raises(ValueError, match="agent_index"):
        rt.act(obs[0, 0], agent_index=3)
    with pytest.raises(ValueError, match="observations of 10"):
        rt.act(np.zeros((3, 9)))


def test_sampled_actions_follow_the_probabilities(tmp_path):
    spec = NetworkSpec(obs_dim=6, n_agents=2, n_actions=7, hidden=(8,))
    _, _, _, rt = _make(tmp_path, spec)
    obs = np.tile(np.random.default_rng(3).normal(size=(1, 2, 6)), (20000, 1, 1))
    actions = rt.act(obs, greedy=False, rng=np.random.default_rng(4))
    freq = np.stack([np.bincount(actions[:, u], minlength=7) / 20000 for u in range(2)])
    np.testing.assert_allclose(freq, rt.probabilities(obs[0]), atol=0.015)
    with pytest.raises(ValueError, match="Generator"):
        rt.act(obs, greedy=False)


def test_continuous_runtime_mean_equals_torch(tmp_path):
    spec = NetworkSpec(obs_dim=12, n_agents=2, n_actions=None, hidden=(32,))
    net, mean, std, rt = _make(tmp_path, spec)
    obs = np.random.default_rng(5).normal(size=(64, 2, 12)).astype(np.float32)
    x = np.clip((obs - mean) / std, -5, 5).astype(np.float32)
    with torch.no_grad():
        want = net(torch.from_numpy(x)).numpy()
    np.testing.assert_allclose(rt.act(obs), want, atol=1e-5)
    assert rt.act(obs, greedy=False, rng=np.random.default_rng(0)).shape == (64, 2, 3)
    with pytest.raises(ValueError, match="continuous"):
        rt.probabilities(obs)


def test_importing_the_runtime_does_not_import_torch():
    code = ("import sys, policy.runtime.numpy_runtime, policy.runtime.artifact, policy.rollout; "
            "assert 'torch' not in sys.modules, 'torch was imported'")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


def test_a_policy_without_agent_index_flies_any_team_size_row_by_row(tmp_path):
    spec = NetworkSpec(obs_dim=12, n_agents=8, n_actions=7, hidden=(16,), agent_index=False)
    net, mean, std, rt = _make(tmp_path, spec)
    assert rt.contract.n_agents is None  # flies any team size
    for team in (1, 3, 32):
        obs = np.random.default_rng(team).normal(size=(4, team, 12)).astype(np.float32)
        got = rt.probabilities(obs)
        assert got.shape == (4, team, 7)
        x = np.clip((obs.astype(np.float64) - mean) / std, -5, 5).astype(np.float32)
        with torch.no_grad():  # torch's network, row by row as one-UAV teams
            want = torch.softmax(net.body(torch.from_numpy(x.reshape(-1, 1, 12)), index_inputs=0), -1).numpy()
        np.testing.assert_allclose(got.reshape(-1, 7), want.reshape(-1, 7), atol=1e-5)
        np.testing.assert_allclose(rt.probabilities(obs[0, -1], agent_index=0), got[0, -1], atol=1e-12)
