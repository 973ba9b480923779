"""Recurrent PPO (``memory="gru"``): the state reset at episode starts in rollouts, sequence
masking in the replay, the memory task a memoryless policy cannot solve, and the evaluation
controller's state."""

import numpy as np
import torch

from policy.policy_controller import RuntimeController
from policy.runtime.artifact import read_artifact, save_artifact
from policy.runtime.numpy_runtime import PolicyRuntime
from policy.train.ppo import PPOConfig, PPOTrainer
from policy.train.recurrent import RecurrentPolicyNet, recurrent_spec
from tests.policy.train.cue_env import CueEnv

LENGTH = 5


def _trainer(scenario, memory, n_envs=32, n_steps=16, seed=0):
    config = PPOConfig(n_envs=n_envs, n_steps=n_steps, lr=3e-3, hidden=(32,), memory=memory)
    return PPOTrainer(scenario, config, seed=seed, env=CueEnv(n_envs, length=LENGTH, seed=seed))


def _greedy_success(trainer, folder, episodes_per_env=4):
    """Greedy success on fresh cue episodes, through the exported artifact and the numpy runtime."""
    rt = PolicyRuntime(_artifact(trainer.export(), folder))
    env = CueEnv(64, length=LENGTH, seed=99)
    obs, state, found = env.reset(), rt.initial_state((64, env.n_uav)), []
    for _ in range(LENGTH * episodes_per_env):
        starts = env.state.step == 0
        state = np.where(starts[:, None, None], np.float32(0), state)
        actions, state = rt.step(obs, state) if rt.state_dim else (rt.act(obs), state)
        obs, _, _, _, info = env.step(actions)
        if "episode" in info:
            found.append(info["episode"]["success"])
    return float(np.concatenate(found).mean())


def _artifact(exported, folder):
    path = folder / f"cue-{exported.spec.memory}.npz"
    save_artifact(path, spec=exported.spec, weights=exported.weights, obs_mean=exported.obs_mean,
                  obs_std=exported.obs_std, obs_clip=exported.obs_clip, layout_version=0, obs_names=None,
                  action_set={"name": "cue", "n": 2}, scenario_name="cue", scenario_sha256="0" * 64, training={})
    return read_artifact(path)


def test_rollout_stores_the_state_and_zeroes_it_at_every_episode_start(tiny_scenario):
    trainer = _trainer(tiny_scenario, "gru", n_envs=4, n_steps=12)
    buf, _ = trainer._rollout()
    starts, memory = buf["starts"], buf["memory"]
    assert memory.shape == (12, 4, 2, 32) and starts.shape == (12, 4, 2)
    assert starts[0].all()  # the first rollout begins every episode
    # an episode starts exactly one step after one ended (CueEnv: every LENGTH steps)
    expected = np.zeros(12, bool)
    expected[::LENGTH] = True
    np.testing.assert_array_equal(starts[:, 0, 0], expected)
    np.testing.assert_array_equal(starts[1:], buf["dones"][:-1])
    assert not memory[starts].any()  # the state is zero where an episode starts
    assert (np.abs(memory[~starts]).max(axis=-1) > 0).all()  # and carried everywhere else
    # the next rollout starts from the state the last one left
    next_buf, _ = trainer._rollout()
    np.testing.assert_array_equal(next_buf["memory"][0], trainer_state_after(buf, trainer))


def trainer_state_after(buf, trainer):
    """The state the trainer carried into its second rollout, recomputed from the first one."""
    with torch.no_grad():
        obs = torch.from_numpy(buf["obs"][-1])
        _, state = trainer.policy.step(obs, torch.from_numpy(buf["memory"][-1]))
    state = state.numpy()
    ended = buf["dones"][-1]
    return np.where(ended[..., None], np.float32(0), state)


def test_the_replay_masks_the_sequence_at_episode_starts():
    spec = recurrent_spec(obs_dim=27, n_agents=1, n_actions=3, hidden=(16,), peer_offset=3,
                          peer_slots=3, peer_features=8, memory_dim=8)
    torch.manual_seed(0)
    net = RecurrentPolicyNet(spec)
    T, start = 7, 4
    obs = torch.randn(T, 2, 1, spec.obs_dim, requires_grad=True)
    starts = torch.zeros(T, 2, 1, dtype=torch.bool)
    starts[start, 0] = True  # env 0 starts a new episode at step 4, env 1 does not
    state0 = torch.randn(2, 1, 8)
    out = net.unroll(obs, state0, starts)
    # after the start, env 0's outputs are those of a fresh sequence from zeros
    fresh = net.unroll(obs[start:, :1].detach(), torch.zeros(1, 1, 8), torch.zeros(T - start, 1, 1, dtype=torch.bool))
    torch.testing.assert_close(out[start:, :1], fresh, atol=1e-6, rtol=0)
    # and no gradient crosses the boundary, while it does for env 1
    out[start:].sum().backward()
    assert obs.grad[:start, 0].abs().max() == 0
    assert obs.grad[:start, 1].abs().max() > 0


def test_a_short_seeded_run_learns_the_cue_task_only_with_memory(tmp_path, tiny_scenario):
    torch.set_num_threads(1)
    results = {}
    for memory in ("gru", "none"):
        trainer = _trainer(tiny_scenario, memory)
        for _ in range(15):
            trainer.iterate()
        results[memory] = _greedy_success(trainer, tmp_path)
    # two UAVs per env, each a coin flip without memory: a memoryless team matches 25 % of the time
    assert results["gru"] >= 0.95, results
    assert results["none"] <= 0.45, results


def test_checkpointed_state_resumes_the_rollout_exactly(tiny_scenario):
    a = _trainer(tiny_scenario, "gru", n_envs=4, n_steps=7)
    a.iterate()
    state = a.state_dict()
    b = _trainer(tiny_scenario, "gru", n_envs=4, n_steps=7)
    b.load_state_dict(state, a.env)
    np.testing.assert_array_equal(b.memory, a.memory)
    np.testing.assert_array_equal(b.starts, a.starts)
    assert b.identity()["config"]["memory"] == "gru"
    assert "memory" not in _trainer(tiny_scenario, "none", n_envs=4, n_steps=7).identity()["config"]


def test_the_evaluation_controller_zeroes_the_state_of_envs_whose_episode_starts(tmp_path, tiny_scenario):
    trainer = _trainer(tiny_scenario, "gru", n_envs=3, n_steps=4)
    rt = PolicyRuntime(_artifact(trainer.export(), tmp_path))
    controller = RuntimeController(rt, greedy=False, seed=1)
    env = CueEnv(3, length=LENGTH, seed=5)
    obs = env.reset()
    controller.reset(env)
    assert controller.state.shape == (3, 2, 32) and not controller.state.any()
    for _ in range(LENGTH - 1):
        obs, *_ = env.step(controller.act(env, obs))
    carried = controller.state.copy()
    assert np.abs(carried).max() > 0
    env.state.step[1] = 0  # env 1 begins a new episode: its state must not carry over
    fresh = rt.step(obs[1:2], rt.initial_state((1, 2)), greedy=True)[1]
    controller.greedy = True
    controller.act(env, obs)
    np.testing.assert_allclose(controller.state[1:2], fresh, atol=1e-6)
    kept = rt.step(obs[0:1], carried[0:1], greedy=True)[1]
    np.testing.assert_allclose(controller.state[0:1], kept, atol=1e-6)


def test_a_gru_run_on_two_uavs_records_its_mode_and_flies_a_team_of_five(tmp_path, tiny_scenario):
    import itertools

    from policy.evaluate import evaluate
    from policy.runtime.artifact import load_artifact
    from policy.train.loop import Budget, RunSetup, run_training
    from sim.scenario import load_scenario
    from tests.policy.conftest import TINY_TOML

    trainer = PPOTrainer(tiny_scenario, PPOConfig(n_envs=16, n_steps=32, lr=1e-3, memory="gru"), seed=0)
    setup = RunSetup(run_dir=tmp_path / "gru", scenario=tiny_scenario, command="test gru", seed=0,
                     eval_episodes=32, eval_seed=5)
    ticks = itertools.count()
    summary = run_training(trainer, setup, Budget(max_iterations=2), clock=lambda: float(next(ticks)))
    art = load_artifact(summary["policy"], scenario=tiny_scenario, strict_scenario=True)
    assert art.spec.memory == "gru" and art.state_dim == art.spec.memory_dim > 0
    assert art.recommended_mode == summary["recommended_mode"] in ("greedy", "sampled")
    assert art.evaluation["sampled"]["mode"] == "sampled" and art.evaluation["mode"] == "greedy"
    starts = "starts = [[1.5, 0.5, 1.5], [4.5, 0.5, 1.5], [0.5, 0.5, 0.5], [5.5, 0.5, 0.5], [3.0, 0.5, 2.5]]"
    five_path = tmp_path / "tiny5.toml"
    five_path.write_text(TINY_TOML.replace("starts = [[1.5, 0.5, 1.5], [4.5, 0.5, 1.5]]", starts))
    five = load_scenario(five_path)
    assert five.n_uav == 5
    controller = RuntimeController.from_file(summary["policy"], five)  # another team size: loads and flies
    result = evaluate(five, lambda: controller, episodes=4, seed=0, n_envs=4)
    assert result.summary["episodes"] == 4
    assert controller.state.shape == (4, 5, art.state_dim)
