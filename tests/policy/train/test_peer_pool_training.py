"""``--peer-pool`` end to end: a PPO run whose observations carry the team pooled over every
received peer (``sim/peer_pool.py``) records it in its artifact and its ONNX contract; every
place that flies the policy (``swarmsearch eval``'s controllers, the agent's decision maker)
appends the same values, before any advice; and the agent's decision does not depend on the
order in which it heard its peers, while it does see peers beyond the nearest three."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest

from policy.evaluate import evaluate
from policy.policy_controller import RuntimeController
from policy.runtime.artifact import load_artifact
from policy.runtime.contract import PolicyContract, PolicyContractError, parse_contract_fields
from policy.runtime.numpy_runtime import NumpyPolicy, PolicyRuntime
from policy.train.api import train
from policy.train.config import TrainConfig
from policy.train.ppo import PPOConfig, PPOTrainer
from sim.env import SearchEnv
from sim.geo import world_to_ned_m
from sim.observation import observation_layout
from sim.peer_pool import PEER_POOL_PART, PEER_POOL_SIZE, peer_pool_features
from sim.scenario import load_scenario
from sitl_bridge.agent.decision import DecisionInputs, DecisionMaker
from sitl_bridge.agent.safety import PeerEstimate

LARGE = load_scenario("large")
MPU = LARGE.space.meters_per_unit


def _clock():
    counter = itertools.count()
    return lambda: float(next(counter))


@pytest.fixture(scope="module")
def pooled_artifact(tmp_path_factory) -> Path:
    """A pooled policy trained for two iterations on ``large`` (8 UAVs), with the lawnmower's advice."""
    out = tmp_path_factory.mktemp("pooled") / "run"
    config = TrainConfig(scenario="large", out=out, device="cpu", uav_steps=2 * 4 * 8 * 8, n_envs=4, n_steps=8,
                         hidden=(16,), eval_episodes=2, checkpoint_every_s=0.0, peer_pool=True,
                         advisor="lawnmower", advice_coef=0.2, agent_index=False)
    return Path(train(config, clock=_clock()).artifact_path)


def test_the_trainer_reads_the_pool_between_the_observation_and_the_advice() -> None:
    trainer = PPOTrainer(LARGE, PPOConfig(n_envs=2, n_steps=4, hidden=(16,), peer_pool=True, advisor="lawnmower"),
                         seed=0)
    names = trainer.env.layout.names
    assert names[-2:] == (PEER_POOL_PART, "advice")
    base = observation_layout(LARGE).dim
    assert trainer.env.obs_dim == base + PEER_POOL_SIZE + trainer.env.action_set.n
    obs = trainer.env.reset()
    assert np.allclose(obs[..., base:base + 16].sum(axis=-1), 1.0)  # 7 peers each, shared among the sectors
    assert np.array_equal(obs[..., base + PEER_POOL_SIZE:].sum(axis=-1), np.ones((2, 8)))  # the advice, one-hot
    buf, _ = trainer.collect_rollout()
    assert buf["obs"].shape[-1] == trainer.env.obs_dim


def test_a_pooled_run_records_the_pool_and_is_evaluated_with_it(pooled_artifact: Path) -> None:
    artifact = load_artifact(pooled_artifact)
    assert artifact.peer_pool and artifact.advisor == "lawnmower"
    names = artifact.header["observation"]["names"]
    assert names[-1] == "advice[6]" and names[-8] == f"{PEER_POOL_PART}[{PEER_POOL_SIZE - 1}]"
    contract = PolicyRuntime.from_file(pooled_artifact).contract
    assert contract.peer_pool and contract.obs_dim == observation_layout(LARGE).dim + PEER_POOL_SIZE + 7
    contract.check_against(layout_version=3, obs_dim=observation_layout(LARGE).dim, action_set="axis6+hover",
                           n_actions=7, n_uav=32, what="pooled")  # any team size
    controller = RuntimeController.from_file(pooled_artifact, LARGE)
    env = SearchEnv(LARGE, n_envs=2, seed=0)
    obs = env.reset()
    controller.reset(env)
    assert controller.act(env, obs).shape == (2, 8)
    result = evaluate(LARGE, lambda: RuntimeController.from_file(pooled_artifact, LARGE), episodes=2, seed=0,
                      n_envs=2)
    assert result.summary["episodes"] == 2


def test_a_contract_without_the_pool_is_refused_by_what_it_lacks() -> None:
    pooled = PolicyContract(layout_version=3, obs_dim=105 + PEER_POOL_SIZE, action_set="axis6+hover",
                            n_actions=7, peer_pool=True)
    pooled.check_against(layout_version=3, obs_dim=105, action_set="axis6+hover", n_actions=7, n_uav=8)
    unpooled = PolicyContract(layout_version=3, obs_dim=105 + PEER_POOL_SIZE, action_set="axis6+hover", n_actions=7)
    with pytest.raises(PolicyContractError, match=r"expects observations of 125 values, the scenario gives 105$"):
        unpooled.check_against(layout_version=3, obs_dim=105, action_set="axis6+hover", n_actions=7, n_uav=8)
    wrong = PolicyContract(layout_version=3, obs_dim=105, action_set="axis6+hover", n_actions=7, peer_pool=True)
    with pytest.raises(PolicyContractError, match=r"the scenario gives 105 \+ 20 of the peer pool"):
        wrong.check_against(layout_version=3, obs_dim=105, action_set="axis6+hover", n_actions=7, n_uav=8)
    assert PolicyContract.from_metadata(pooled.as_metadata()) == pooled
    assert parse_contract_fields(["peer_pool=TRUE"]) == {"swarmsearch.peer_pool": "True"}
    with pytest.raises(PolicyContractError, match="peer_pool must be true or false, got 'maybe'"):
        parse_contract_fields(["peer_pool=maybe"])
    meta = {**pooled.as_metadata(), "swarmsearch.peer_pool": "yes"}
    with pytest.raises(PolicyContractError, match=r"'swarmsearch\.peer_pool' must be true or false"):
        PolicyContract.from_metadata(meta)


def test_peer_pool_options_are_checked() -> None:
    with pytest.raises(ValueError, match="--peer-pool is built in this process"):
        TrainConfig("paper", Path("o"), peer_pool=True, ray="local")
    with pytest.raises(ValueError, match="--peer-pool is an option of --algo ppo"):
        TrainConfig("paper", Path("o"), algo="paper", peer_pool=True)


def _peers(positions_world: np.ndarray) -> list[PeerEstimate]:
    return [PeerEstimate(pos_ned_m=world_to_ned_m(p, MPU), vel_ned_m_s=np.zeros(3)) for p in positions_world]


def _decision_inputs(own_world: np.ndarray, peers_world: np.ndarray) -> DecisionInputs:
    return DecisionInputs(pos_ned_m=world_to_ned_m(own_world, MPU), vel_ned_m_s=np.zeros(3), obstacles=[],
                          peers=_peers(peers_world), visits=np.zeros(LARGE.space.grid_shape, np.int64),
                          found_targets=0, step=3)


def test_the_agent_appends_the_same_pool_whatever_the_order_it_heard_its_peers(pooled_artifact: Path) -> None:
    runtime = PolicyRuntime.from_file(pooled_artifact, scenario=LARGE)
    learned = NumpyPolicy(runtime)
    maker = DecisionMaker(LARGE, learned, uav=0)
    rng = np.random.default_rng(7)
    own = np.array([20.0, 20.0, 3.0])
    peers = rng.uniform([0.0, 0.0, 0.5], [40.0, 40.0, 5.5], size=(31, 3))  # a 32-UAV team
    obs = maker.observation(_decision_inputs(own, peers))
    base = observation_layout(LARGE).dim
    assert obs.shape == (base + PEER_POOL_SIZE,)
    np.testing.assert_allclose(obs[base:], peer_pool_features(LARGE, own, peers, np.ones(31, bool)), atol=1e-5)
    probabilities = runtime.probabilities(np.concatenate([obs, np.eye(7, dtype=np.float32)[2]])[None])
    for _ in range(4):
        shuffled = maker.observation(_decision_inputs(own, peers[rng.permutation(31)]))
        np.testing.assert_allclose(shuffled, obs, atol=1e-6)
        again = runtime.probabilities(np.concatenate([shuffled, np.eye(7, dtype=np.float32)[2]])[None])
        np.testing.assert_allclose(again, probabilities, atol=1e-6)
    far = np.argmax(np.linalg.norm(peers - own, axis=1))
    moved = peers.copy()
    moved[far] = own + (own - peers[far]) * 0.9  # the farthest peer to the other side: not among the nearest 3
    seen = maker.observation(_decision_inputs(own, moved))
    np.testing.assert_array_equal(seen[:base], obs[:base])  # the nearest-peer slots cannot tell
    assert not np.allclose(seen[base:], obs[base:])  # the pool does


def test_an_onnx_export_declares_the_pool_and_flies_as_the_artifact(pooled_artifact: Path, tmp_path: Path) -> None:
    pytest.importorskip("onnxruntime")
    pytest.importorskip("onnx")
    from policy.runtime.loading import load_deployable_policy
    from policy.train.onnx_export import export_onnx

    runtime = PolicyRuntime.from_file(pooled_artifact, scenario=LARGE)
    model = load_deployable_policy(str(export_onnx(runtime, tmp_path / "pooled.onnx")), LARGE)
    assert model.contract.peer_pool and model.contract.obs_dim == runtime.obs_dim
    obs = np.random.default_rng(0).standard_normal(runtime.obs_dim).astype(np.float32)
    np.testing.assert_array_equal(model.act(obs, model.initial_state(), agent_index=0)[0],
                                  runtime.act(obs[None], greedy=True)[0])
