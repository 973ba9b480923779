"""``--algo paper``: Algorithm 1 of the paper, as written.

* Distributed: every UAV has its own policy network (no shared parameters), fed its own
  observation, trained on its own reward (eq. 19).
* Epsilon-greedy action choice (section 2): with probability 1 - epsilon the UAV takes its
  network's most probable action, with probability epsilon a uniformly random one; epsilon
  starts at the scenario's value (Table 1: 0.5) and decays per episode (``schedules``).
* Each epoch k (Algorithm 1, lines 2-16): reset the worlds (line 3), fly one trajectory per
  world up to T = ``max_steps`` (lines 5-11), compute every UAV's discounted return
  J = sum_t gamma^(t-1) r_t (eq. 6, line 13; gamma = the scenario's 0.99), the loss
  -sum_k J(tau_k) log p(tau_k | theta) (eq. 20) with log p(tau | theta) = sum_t log pi(a_t | s_t),
  and one plain gradient-ascent step theta <- theta + eta grad E[J] (eq. 22, SGD, no momentum).
  Running ``n_envs`` worlds at once gives n_k = n_envs trajectories per update; the loss is
  averaged over them (eq. 20 / n_k) so eta does not depend on n_envs. ``n_envs = 1`` is the
  paper's one trajectory per epoch.
* Stopping rule: the variance of the last ``stop_window`` 100-episode averages of the return
  falls below ``stop_threshold`` (:mod:`policy.train.stopping`), or the episode budget runs out.

No baseline, no normalisation, no clipping: that is the method the paper reports, and what
this trainer is for (a reference point; ``--algo ppo`` is the one that converges fast).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast

import numpy as np
import torch

from policy.train.base import (
    BatchedTrainer,
    ExportedPolicy,
    IterationResult,
    config_to_dict,
    numpy_state,
    restore_numpy_state,
    seeded_build,
    to_tensor,
)
from policy.train.episode_stats import EPISODE_KEYS
from policy.train.losses import paper_loss
from policy.train.network import PolicyNet, export_arrays
from policy.train.returns import discounted_return
from policy.train.schedules import EpsilonSchedule
from policy.train.stopping import VarianceStoppingRule
from sim.env import SearchEnv
from sim.scenario import Scenario


@dataclass(frozen=True)
class PaperConfig:
    """Algorithm 1 settings. None takes the scenario's value (epsilon 0.5, gamma 0.99)."""

    n_envs: int = 16
    lr: float = 1e-4
    gamma: float | None = None
    epsilon_start: float | None = None
    epsilon_end: float = 0.01
    epsilon_decay_episodes: float = 5000.0
    epsilon_kind: str = "exponential"
    hidden: tuple[int, ...] = (64, 64)
    stop_block: int = 100
    stop_window: int = 10
    stop_threshold: float = 25.0
    ablate_avoidance: bool = False

    def to_dict(self) -> dict:
        return config_to_dict(self)


class PaperTrainer(BatchedTrainer):
    """Algorithm 1 over a batched :class:`SearchEnv` (see the module docstring)."""

    algo = "paper"

    def __init__(self, scenario: Scenario, config: PaperConfig, seed: int,
                 device: torch.device | str = "cpu") -> None:
        if scenario.uav.action_set == "continuous":
            raise ValueError("--algo paper needs a discrete action set (epsilon-greedy over actions); "
                             f"scenario '{scenario.name}' uses 'continuous'")
        super().__init__(scenario, config, seed, device, per_agent=True, agent_index=False)
        self.policy = seeded_build(seed, lambda: PolicyNet(self.spec)).to(self.device)
        self.optimizer = torch.optim.SGD(self.policy.parameters(), lr=config.lr)
        start = scenario.training.epsilon if config.epsilon_start is None else config.epsilon_start
        self.epsilon = EpsilonSchedule(start=start, end=min(config.epsilon_end, start),
                                       decay_episodes=config.epsilon_decay_episodes, kind=config.epsilon_kind)
        self.stopping = VarianceStoppingRule(config.stop_block, config.stop_window, config.stop_threshold)
        self.rng = np.random.default_rng(np.random.SeedSequence([seed, 1]))
        self.episodes_done = 0

    # ------------------------------------------------------------------ bookkeeping
    def identity(self) -> dict:
        return {"scenario_sha256": self.scenario.sha256, "seed": self.seed, "config": self.config.to_dict()}

    def state_dict(self) -> dict:
        return {"policy": self.policy.state_dict(), "optimizer": self.optimizer.state_dict(),
                "rng": numpy_state(self.rng), "episodes_done": self.episodes_done,
                "stopping": self.stopping.state_dict()}

    def load_state_dict(self, state: dict, env: SearchEnv) -> None:
        self.policy.load_state_dict(state["policy"])
        self.optimizer.load_state_dict(state["optimizer"])
        restore_numpy_state(self.rng, state["rng"])
        self.episodes_done = int(state["episodes_done"])
        self.stopping.load_state_dict(state["stopping"])
        self.env = env

    def export(self) -> ExportedPolicy:
        dim = self.spec.obs_dim
        return ExportedPolicy(self.spec, export_arrays(self.policy), np.zeros(dim), np.ones(dim), 1e9)

    # ------------------------------------------------------------------ Algorithm 1
    def _choose(self, obs: np.ndarray, epsilon: float) -> np.ndarray:
        """Epsilon-greedy: argmax pi with probability 1 - epsilon, else uniform (E, U) int64."""
        with torch.no_grad():
            greedy = self.policy(to_tensor(obs, self.device)).argmax(dim=-1).cpu().numpy()
        explore = self.rng.random(greedy.shape) < epsilon
        random_actions = self.rng.integers(0, self.spec.n_actions, size=greedy.shape)
        return np.where(explore, random_actions, greedy).astype(np.int64)

    def _fly_one_trajectory_each(self, epsilon: float) -> tuple[dict[str, np.ndarray], dict]:
        """Lines 3-11: reset every world and fly until each has finished one episode."""
        E, U, T = self.env.n_envs, self.env.n_uav, self.scenario.episode.max_steps
        obs = self.env.reset()
        buf = {"obs": np.zeros((T, E, U, self.spec.obs_dim), np.float32), "actions": np.zeros((T, E, U), np.int64),
               "rewards": np.zeros((T, E, U)), "mask": np.zeros((T, E, U), bool)}
        ended = np.zeros(E, bool)
        episodes = {k: np.full(E, np.nan) for k in EPISODE_KEYS}
        steps = 0
        for t in range(T):
            actions = self._choose(obs, epsilon)
            buf["obs"][t], buf["actions"][t] = obs, actions
            with self.phases.phase("env"):
                obs, reward, _, _, info = self.env.step(actions)
            live = info["active"] & ~ended[:, None]
            buf["rewards"][t] = np.where(live, reward, 0.0)
            buf["mask"][t] = live
            steps = t + 1
            if "episode" in info:
                ep = info["episode"]
                first = ~ended[ep["env_index"]]
                for k in EPISODE_KEYS:
                    episodes[k][ep["env_index"][first]] = ep[k][first]
                ended[ep["env_index"]] = True
            if ended.all():
                break
        return {k: v[:steps] for k, v in buf.items()}, episodes

    def iterate(self) -> IterationResult:
        """One epoch of Algorithm 1 over ``n_envs`` worlds (n_k = n_envs trajectories)."""
        epsilon = self.epsilon.value(self.episodes_done)
        with self.phases.phase("rollout"):
            buf, episodes = self._fly_one_trajectory_each(epsilon)
        with self.phases.phase("update"):
            return self._learn(buf, episodes, epsilon)

    def _learn(self, buf: dict[str, np.ndarray], episodes: dict, epsilon: float) -> IterationResult:
        """Lines 12-15 on the flown trajectories: returns, the loss of eq. 20, one gradient step."""
        J = discounted_return(buf["rewards"], self.gamma, buf["mask"])                 # (E, U), eq. 6
        log_pi = torch.log_softmax(self.policy(to_tensor(buf["obs"].reshape(-1, *buf["obs"].shape[2:]),
                                                         self.device)), dim=-1)
        actions = to_tensor(buf["actions"].reshape(-1, self.spec.n_agents), self.device)
        taken = log_pi.gather(-1, actions[..., None])[..., 0].reshape(buf["actions"].shape)  # (T, E, U)
        mask = to_tensor(buf["mask"], self.device)
        log_p_tau = (taken * mask).sum(dim=0)                                          # (E, U)
        J_t = to_tensor(J, self.device).float()
        # eq. 20 per UAV, averaged over the n_k trajectories; the UAVs' networks share nothing,
        # so summing their losses gives each network exactly its own gradient.
        loss = cast(torch.Tensor,  # a tensor: a scenario has at least one UAV
                    sum(paper_loss(J_t[:, u], log_p_tau[:, u], reduction="mean") for u in range(self.spec.n_agents)))
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()                                                          # eq. 22
        self.episodes_done += self.env.n_envs
        stop = self.stopping.update(J.mean(axis=1))
        uav_steps = buf["rewards"].shape[0] * self.env.n_envs * self.env.n_uav
        return IterationResult(
            episodes=episodes, uav_steps=uav_steps, stop=stop,
            losses={"loss": float(loss.item()), "policy_loss": float(loss.item()), "epsilon": epsilon,
                    "stop_variance": self.stopping.variance()})
