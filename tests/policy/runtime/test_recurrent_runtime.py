"""The recurrent policy's numpy runtime against torch, its artifact, and its peer encoder."""

import numpy as np
import pytest
import torch

from policy.runtime.artifact import load_artifact, save_artifact
from policy.runtime.contract import DeployablePolicy
from policy.runtime.numpy_runtime import NumpyPolicy, PolicyRuntime
from policy.train.recurrent import RecurrentPolicyNet, export_recurrent_arrays, import_recurrent_arrays, recurrent_spec

ACTION_SET = {"name": "axis6+hover", "n": 7, "directions": None}
OWN_DIM, SLOTS, FEATURES = 13, 3, 8
OBS_DIM = OWN_DIM + SLOTS * FEATURES


def _spec(n_actions=7):
    return recurrent_spec(obs_dim=OBS_DIM, n_agents=4, n_actions=n_actions, hidden=(32, 24), peer_offset=9,
                          peer_slots=SLOTS, peer_features=FEATURES, memory_dim=20)


def _net(spec, seed=0):
    torch.manual_seed(seed)
    net = RecurrentPolicyNet(spec)
    with torch.no_grad():  # a head far from the 0.01 init, so probabilities differ between steps
        net.head.weight.normal_(0.0, 0.5)
    return net


def _random_obs(rng, shape):
    """Observations with random peer slots, some absent (all zeros), presence flag last."""
    obs = rng.uniform(-2, 2, (*shape, OBS_DIM)).astype(np.float32)
    slots = obs[..., 9:9 + SLOTS * FEATURES].reshape(*shape, SLOTS, FEATURES)
    present = rng.random((*shape, SLOTS)) < 0.6
    slots[..., -1] = present
    slots *= present[..., None]
    return obs


def _save(tmp_path, net, mean, std, recommended="greedy"):
    action_set = ACTION_SET if net.spec.n_actions is not None else {"name": "continuous", "n": None}
    return save_artifact(tmp_path / "r.npz", spec=net.spec, weights=export_recurrent_arrays(net), obs_mean=mean,
                         obs_std=std, obs_clip=5.0, layout_version=3, obs_names=None, action_set=action_set,
                         scenario_name="large", scenario_sha256="0" * 64, training={"seed": 0},
                         recommended_mode=recommended)


def _identity_peer_norm(rng):
    mean, std = rng.normal(0, 0.3, OBS_DIM), rng.uniform(0.5, 2.0, OBS_DIM)
    mean[9:9 + SLOTS * FEATURES], std[9:9 + SLOTS * FEATURES] = 0.0, 1.0  # as the trainer exports them
    return mean, std


@pytest.mark.parametrize("n_actions", [7, None])
def test_numpy_runtime_equals_torch_over_random_sequences(tmp_path, n_actions):
    net = _net(_spec(n_actions))
    rng = np.random.default_rng(1)
    mean, std = _identity_peer_norm(rng)
    rt = PolicyRuntime.from_file(_save(tmp_path, net, mean, std), layout_version=3)
    T, B, U = 12, 5, 3
    obs = _random_obs(rng, (T, B, U))
    starts = rng.random((T, B, U)) < 0.15
    starts[0] = True
    x = np.clip((obs.astype(np.float64) - mean) / std, -5, 5).astype(np.float32)
    with torch.no_grad():
        want = net.unroll(torch.from_numpy(x), net.initial_state(B, U), torch.from_numpy(starts)).numpy()
    state = rt.initial_state((B, U))
    moved = 0.0
    for t in range(T):
        state = np.where(starts[t][..., None], 0.0, state).astype(np.float32)
        out, _ = rt._recurrent(x[t].astype(np.float64), state.astype(np.float64))
        np.testing.assert_allclose(out, want[t], atol=1e-5)
        actions, state = rt.step(obs[t], state)
        if n_actions is not None:
            np.testing.assert_array_equal(actions, want[t].argmax(-1))
        else:
            np.testing.assert_allclose(actions, want[t], atol=1e-5)
        moved = max(moved, float(np.abs(want[t] - want[max(t - 1, 0)]).max()))
    assert moved > 0.05  # the outputs change with the state: the comparison is not between constants


def test_recurrent_runtime_acts_for_any_team_size_and_through_the_contract(tmp_path):
    net = _net(_spec())
    rng = np.random.default_rng(2)
    rt = PolicyRuntime.from_file(_save(tmp_path, net, *_identity_peer_norm(rng), recommended="sampled"),
                                 layout_version=3, n_agents=32)  # trained on 4: any team size loads
    contract = rt.contract
    assert (contract.n_agents, contract.state_dim, contract.recommended_mode) == (None, 20, "sampled")
    for n_uav in (4, 32):
        actions, state = rt.step(_random_obs(rng, (2, n_uav)), rt.initial_state((2, n_uav)))
        assert actions.shape == (2, n_uav) and state.shape == (2, n_uav, 20) and state.dtype == np.float32
    policy = NumpyPolicy(rt)
    assert isinstance(policy, DeployablePolicy)
    obs = _random_obs(rng, ())
    state = policy.initial_state()
    assert state.shape == (20,) and not state.any()
    action, state = policy.act(obs, state, agent_index=31, greedy=False, rng=np.random.default_rng(0))
    assert action.shape == () and state.shape == (20,) and np.abs(state).max() > 0
    with pytest.raises(ValueError, match="step"):
        rt.act(obs)  # the memoryless call has no state to carry


def test_artifact_round_trip_keeps_the_recurrent_spec_state_dim_and_mode(tmp_path):
    net = _net(_spec())
    rng = np.random.default_rng(3)
    path = _save(tmp_path, net, *_identity_peer_norm(rng), recommended="sampled")
    art = load_artifact(path, layout_version=3)
    assert art.spec == net.spec and art.spec.memory == "gru"
    assert art.state_dim == 20 and art.header["state_dim"] == 20
    assert art.recommended_mode == "sampled"
    back = RecurrentPolicyNet(art.spec)
    import_recurrent_arrays(back, art.weights)
    obs = torch.from_numpy(_random_obs(rng, (4, 2, 3)))
    starts = torch.zeros(4, 2, 3, dtype=torch.bool)
    with torch.no_grad():
        torch.testing.assert_close(back.unroll(obs, back.initial_state(2, 3), starts),
                                   net.unroll(obs, net.initial_state(2, 3), starts))


def test_shuffled_peer_slots_give_the_same_action_distribution():
    net = _net(_spec())
    rng = np.random.default_rng(4)
    obs = _random_obs(rng, (6, 3, 2))
    shuffled = obs.copy()
    slots = obs[..., 9:9 + SLOTS * FEATURES].reshape(6, 3, 2, SLOTS, FEATURES)
    shuffled[..., 9:9 + SLOTS * FEATURES] = slots[..., [2, 0, 1], :].reshape(6, 3, 2, -1)
    assert not np.array_equal(shuffled, obs)
    starts = torch.zeros(6, 3, 2, dtype=torch.bool)
    with torch.no_grad():
        a = torch.softmax(net.unroll(torch.from_numpy(obs), net.initial_state(3, 2), starts), -1)
        b = torch.softmax(net.unroll(torch.from_numpy(shuffled), net.initial_state(3, 2), starts), -1)
        # an absent slot contributes nothing: filling it with garbage values but flag 0 changes nothing
        garbage = obs.copy()
        g = obs[..., 9:9 + SLOTS * FEATURES].reshape(6, 3, 2, SLOTS, FEATURES).copy()
        absent = g[..., -1] < 0.5
        g[..., :-1] = np.where(absent[..., None], rng.uniform(-1, 1, g[..., :-1].shape), g[..., :-1])
        garbage[..., 9:9 + SLOTS * FEATURES] = g.reshape(6, 3, 2, -1)
        assert not np.array_equal(garbage, obs)
        c = torch.softmax(net.unroll(torch.from_numpy(garbage), net.initial_state(3, 2), starts), -1)
    assert absent.any()
    torch.testing.assert_close(a, b, atol=1e-6, rtol=0)
    torch.testing.assert_close(a, c, atol=1e-6, rtol=0)
    # and the peers do matter: dropping every peer changes the distribution
    alone = obs.copy()
    alone[..., 9:9 + SLOTS * FEATURES] = 0.0
    with torch.no_grad():
        d = torch.softmax(net.unroll(torch.from_numpy(alone), net.initial_state(3, 2), starts), -1)
    assert (a - d).abs().max() > 1e-3


def test_memoryless_artifacts_still_load_with_state_dim_zero(tmp_path):
    from policy.train.network import NetworkSpec, PolicyNet, export_arrays

    spec = NetworkSpec(obs_dim=10, n_agents=2, n_actions=7, hidden=(8,))
    path = save_artifact(tmp_path / "m.npz", spec=spec, weights=export_arrays(PolicyNet(spec)),
                         obs_mean=np.zeros(10), obs_std=np.ones(10), obs_clip=5.0, layout_version=3,
                         obs_names=None, action_set=ACTION_SET, scenario_name="x", scenario_sha256="0" * 64,
                         training={})
    rt = PolicyRuntime.from_file(path, layout_version=3)
    assert rt.state_dim == 0 and rt.contract.n_agents == 2 and rt.contract.recommended_mode == "greedy"
    obs = np.random.default_rng(5).normal(size=(3, 2, 10))
    actions, state = rt.step(obs, rt.initial_state((3, 2)))
    np.testing.assert_array_equal(actions, rt.act(obs))
    assert state.shape == (3, 2, 0)
