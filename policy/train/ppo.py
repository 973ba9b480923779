"""The default trainer: PPO with one policy shared by every UAV (agent index appended), or,
with ``memory="gru"``, the recurrent team-size-independent actor of :mod:`policy.train.recurrent`.

Why this and not the paper's update (measurements in ``policy/artifacts/README.md``):

* batched rollouts: ``n_envs`` worlds step together, every UAV of every world is a sample;
* generalised advantage estimation with a learned value baseline (local, or centralised
  over all UAVs' observations with ``central_critic``), per-minibatch advantage normalisation,
  PPO's clipped surrogate for several epochs per batch, an entropy bonus;
* observation normalisation (running mean/std, frozen into the artifact) and reward scaling
  by the running standard deviation of the discounted return (the reward of eq. 19 spans
  about -20 to +440 per step);
* parameters shared between UAVs with a one-hot agent index, so every UAV's experience
  trains one network (4x to 8x the data per parameter of per-UAV networks).

Crashed UAVs (``info["active"]`` False) carry no decision and are masked out of every loss;
a UAV's crash ends its own return stream. Episodes cut at ``max_steps`` are treated as ended:
the observation holds ``time_fraction``, so the cut is visible to the value function.

Recurrent PPO (``memory="gru"``, :mod:`policy.train.sequence`): the rollout stores, per step,
the GRU state each UAV acted from and whether an episode started there (the state is zeroed at
every episode start); the update replays each rollout chunk as a sequence from its stored first
state (truncated back-propagation through time over ``n_steps``), in minibatches of whole envs
(the envs are the batch axis, so a sequence is never cut). The peer slots of the observation are
not normalised (their statistics differ per slot, which would break the peer encoder's
permutation invariance): the artifact stores mean 0 and std 1 for them. The critic stays
memoryless (``central_critic`` gives it every UAV's observation).

Where the time goes (issue 16; ``swarmsearch bench train`` splits it into env, acting and
update): the update's products and elementwise passes, then the env, then acting. Acting runs
in inference mode on one torch thread, the policy and a local critic fused into one network
(:class:`policy.train.network.ActingNet`); buffers are float32. The memoryless update evaluates
each minibatch in chunks of :data:`UPDATE_CHUNK_SAMPLES` samples whose gradients are summed
(the same gradient; a chunk's activations stay in the CPU's caches), shared out among
``update_threads`` threads (``--threads``; in chunk order, so the weights do not depend on the
count). The learning per UAV-step is the pre-issue-16 trainer's (same losses, same order of
random draws; ``swarmsearch plot --compare`` overlays the curves).

Imitation first (``imitate``, ``swarmsearch train --imitate lawnmower``): for its first
``imitate_uav_steps`` UAV-steps a scripted baseline flies the rollouts, the actor's loss is the
cross-entropy to the expert's actions and the critic learns the expert's returns, both in the
same update loop; then PPO goes on from that policy. Handed over at once, the cloned policy
loses half of what it learned within a million UAV-steps (on ``evasive`` the targets found per
training episode fall from the expert's 4.7 to 2.3, and PPO brings them back to 3.5 only): its
own small errors lead it to states the expert never showed it. With ``imitate_handover_uav_steps``
the hand-over is gradual instead, as Jump-Start RL does it (Uchendu et al., ICML 2023): the expert
flies each episode's first ``h`` steps and the policy the rest, ``h`` falling linearly from the
episode's time limit to 0 over that many UAV-steps; the policy's PPO loss covers the steps it
flies, the imitation loss the expert's (the ``expert`` mask of the rollout), so it learns first to
finish searches the expert began, then to run more and more of them. From scratch, PPO needs
tens of millions of UAV-steps before a team sweeps the space at all (``large``: 140 M for 90 %);
started from a sweep it spends its budget improving one.
"""

from __future__ import annotations

import logging
from concurrent.futures import ThreadPoolExecutor
from contextlib import ExitStack
from dataclasses import dataclass
from typing import NamedTuple, cast

import numpy as np
import torch

from policy.advice import AdvisedEnv, check_advisor
from policy.baselines import get_baseline
from policy.runtime.normalization import RunningMeanStd
from policy.train.base import (
    BatchedTrainer,
    ExportedPolicy,
    IterationResult,
    config_to_dict,
    numpy_state,
    restore_numpy_state,
    sample_discrete,
    seeded_build,
    to_tensor,
    torch_threads,
)
from policy.train.episode_stats import concat_episodes
from policy.train.losses import entropy_bonus, imitation_loss, ppo_clip_loss, value_loss
from policy.train.network import ActingNet, PolicyNet, ValueNet, export_arrays
from policy.train.recurrent import RecurrentPolicyNet, export_recurrent_arrays
from policy.train.returns import gae
from policy.train.sequence import MEMORIES, env_minibatches, recurrent_spec_for, reset_where
from sim.env import SearchEnv
from sim.scenario import Scenario

log = logging.getLogger(__name__)

#: samples (rows x UAVs) per forward/backward pass of the memoryless update on the CPU
UPDATE_CHUNK_SAMPLES = 4096


class LossWeights(NamedTuple):
    """The weights of the entropy bonus and of the advice prior in one update's loss."""

    entropy: float
    advice: float


@dataclass(frozen=True)
class PPOConfig:
    """PPO hyper-parameters; ``gamma`` None takes the scenario's (Table 1: 0.99).

    anneal_uav_steps: when set, the learning rate falls linearly to 5% of ``lr`` and the
    entropy coefficient from ``ent_coef`` to ``ent_coef_final`` (default ``ent_coef``) over
    that many UAV-steps, then stays there.

    team_reward: in [0, 1], the share of each UAV's training reward that is its team's mean
    reward this step (over the UAVs flying at its start): 0 trains on eq. 19 per UAV as the
    paper does, 1 on the team's mean alone. The paper pays r0 only to the UAV that finds a
    target, so UAVs race for the same one; a share of the team's reward pays the others for
    spreading out. Episode returns in the logs stay eq. 19's.

    memory: ``"none"`` (the MLP with a one-hot agent index) or ``"gru"`` (the recurrent actor,
    no agent index, any team size; module docstring).

    imitate: the name of a scripted baseline (:mod:`policy.baselines`) that flies the rollouts of
    the first ``imitate_uav_steps`` UAV-steps: the actor learns its actions (behaviour cloning,
    :func:`policy.train.losses.imitation_loss`, the entropy bonus kept) and the critic its
    returns, so PPO starts from the expert's level with a critic that already knows what its
    states are worth; None (the default) starts from random weights. imitate_handover_uav_steps:
    UAV-steps of the gradual hand-over after it (the module docstring; 0: at once).

    advisor: the name of a scripted baseline whose action for each UAV is appended to its
    observation (:mod:`policy.advice`: the policy learns when to follow the planner and when to
    leave it); None (the default): the observation alone. advice_coef: with an advisor, the
    weight of the cross-entropy to the advisor's action added to PPO's loss on every decision (a
    prior the policy leaves only where its advantages pay for it; without it PPO's noisy first
    updates undo the imitation: the entropy of the cloned policy rose from 0.9 to 1.8 nats within
    five iterations on ``evasive``); 0 (the default): none. advice_coef_final: with
    ``anneal_uav_steps``, the prior's weight falls (or rises) linearly from ``advice_coef`` to
    this over those UAV-steps, as the entropy coefficient does (default ``advice_coef``: fixed),
    so the policy can leave the advisor gradually where its advantages say so.

    agent_index: the memoryless policy reads a one-hot agent index (True, the default: it is
    then built for the training team size); False: no index, so the artifact flies any team
    size (the peers enter as the observation's nearest slots; the critic keeps its index).

    peer_pool: the observation is followed (before any advice) by the team pooled over every
    received peer (:mod:`sim.peer_pool`: where the peers are, by sector, for any team size);
    False (the default): the nearest slots alone.
    """

    n_envs: int = 64
    n_steps: int = 64
    epochs: int = 4
    minibatches: int = 4
    lr: float = 3e-4
    gamma: float | None = None
    lam: float = 0.95
    clip: float = 0.2
    ent_coef: float = 0.01
    ent_coef_final: float | None = None
    anneal_uav_steps: int | None = None
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    hidden: tuple[int, ...] = (64, 64)
    central_critic: bool = False
    team_reward: float = 0.0
    normalize_obs: bool = True
    scale_rewards: bool = True
    ablate_avoidance: bool = False
    memory: str = "none"
    imitate: str | None = None
    imitate_uav_steps: int = 0
    imitate_handover_uav_steps: int = 0
    advisor: str | None = None
    advice_coef: float = 0.0
    advice_coef_final: float | None = None
    agent_index: bool = True
    peer_pool: bool = False

    def __post_init__(self) -> None:
        check_advisor(self.advisor)
        if self.advice_coef < 0 or (self.advice_coef and self.advisor is None):
            raise ValueError(f"advice_coef must be >= 0 and needs an advisor, got {self.advice_coef} "
                             f"with advisor={self.advisor!r}")
        if self.advice_coef_final is not None and (self.advice_coef_final < 0 or not self.advice_coef):
            raise ValueError(f"advice_coef_final must be >= 0 and needs advice_coef > 0, got "
                             f"{self.advice_coef_final} with advice_coef={self.advice_coef}")
        if not 0.0 <= self.team_reward <= 1.0:
            raise ValueError(f"team_reward must lie in [0, 1], got {self.team_reward}")
        if self.memory not in MEMORIES:
            raise ValueError(f"memory must be one of {MEMORIES}, got {self.memory!r}")
        if self.imitate_handover_uav_steps < 0 or (self.imitate is None and self.imitate_handover_uav_steps):
            raise ValueError("imitate_handover_uav_steps must be >= 0 and needs imitate, got "
                             f"{self.imitate_handover_uav_steps} with imitate={self.imitate!r}")
        if self.imitate_uav_steps < 0 or (self.imitate is None) != (self.imitate_uav_steps == 0):
            raise ValueError("imitate names the expert and imitate_uav_steps (> 0) how long it flies: give both "
                             f"or neither, got {self.imitate!r} and {self.imitate_uav_steps}")

    def to_dict(self) -> dict:
        return config_to_dict(self)


def blend_team_reward(reward: np.ndarray, active: np.ndarray, share: float) -> np.ndarray:
    """(E, U) rewards -> (1 - share) * own + share * mean over the env's ``active`` (E, U) UAVs.

    Inactive UAVs keep their own reward (0 once crashed); an env with no active UAV is unchanged.
    """
    if share == 0.0:
        return reward
    n_active = active.sum(axis=1, keepdims=True)
    team = np.where(active, reward, 0.0).sum(axis=1, keepdims=True) / np.maximum(n_active, 1)
    return np.where(active, (1.0 - share) * reward + share * team, reward)


class PPOTrainer(BatchedTrainer):
    """PPO over a batched :class:`SearchEnv` (see the module docstring)."""

    algo = "ppo"

    def __init__(self, scenario: Scenario, config: PPOConfig, seed: int,
                 device: torch.device | str = "cpu", env: SearchEnv | None = None) -> None:
        """``env``: train in this env instead of the scenario's (see :class:`BatchedTrainer`)."""
        super().__init__(scenario, config, seed, device, per_agent=False, agent_index=config.agent_index, env=env)
        self.discrete = self.env.action_set.n is not None
        self.recurrent = config.memory != "none"
        if self.recurrent:
            self.spec = recurrent_spec_for(self.env, tuple(config.hidden))
            self.policy: PolicyNet | RecurrentPolicyNet = seeded_build(
                seed, lambda: RecurrentPolicyNet(self.spec)).to(self.device)
            self._raw_cols = slice(self.spec.peer_offset, self.spec.peer_offset + self.spec.peer_width)
        else:
            self.policy = seeded_build(seed, lambda: PolicyNet(self.spec)).to(self.device)
        self.critic = seeded_build(seed + 1, lambda: ValueNet(self.spec, config.central_critic)).to(self.device)
        self.optimizer = torch.optim.Adam([*self.policy.parameters(), *self.critic.parameters()],
                                          lr=config.lr, eps=1e-5)
        self.rng = np.random.default_rng(np.random.SeedSequence([seed, 1]))
        self.torch_gen = torch.Generator().manual_seed(seed + 2)
        self.obs_rms = RunningMeanStd(self.env.obs_dim)
        self.ret_rms = RunningMeanStd(1)
        self.running_return = np.zeros((self.env.n_envs, self.env.n_uav))
        self.obs = self.env.reset()
        self.uav_steps = 0
        # the recurrent state each UAV acts from next, and whether its episode starts there
        self.memory = np.zeros((self.env.n_envs, self.env.n_uav, self.spec.state_dim), np.float32)
        self.starts = np.ones((self.env.n_envs, self.env.n_uav), bool)
        #: the scripted expert that flies the rollouts while :attr:`imitating` (``config.imitate``)
        self.expert = get_baseline(config.imitate, scenario, seed) if config.imitate is not None else None
        if self.expert is not None:
            self.expert.reset(self.env)
        #: samples per forward/backward pass of the memoryless update (:meth:`_chunks`): small
        #: enough that a chunk's activations stay in the CPU's caches (the products run about twice
        #: as fast at 4096 x 113 as at 32768 x 113); on a GPU, whole minibatches
        self.update_chunk_samples: int | None = UPDATE_CHUNK_SAMPLES if self.device.type == "cpu" else None
        #: threads of the memoryless update on the CPU, each evaluating whole chunks (torch's
        #: thread count when the trainer is built: ``swarmsearch train --threads``); acting uses one
        self.update_threads = torch.get_num_threads() if self.device.type == "cpu" else 1

    # ------------------------------------------------------------------ bookkeeping
    def identity(self) -> dict:
        config = self.config.to_dict()
        if config["team_reward"] == 0.0:  # runs without a team share resume checkpoints from before it existed
            del config["team_reward"]
        if config["memory"] == "none":  # likewise memoryless runs and checkpoints from before memory existed
            del config["memory"]
        if config["imitate"] is None:  # and runs without an expert, from before imitation existed
            del config["imitate"], config["imitate_uav_steps"]
        if config["imitate_handover_uav_steps"] == 0:  # and runs handed over at once, from before the hand-over
            del config["imitate_handover_uav_steps"]
        if config["advisor"] is None:  # and runs without advice, from before advice existed
            del config["advisor"]
        if config["advice_coef"] == 0.0:
            del config["advice_coef"]
        if config["advice_coef_final"] is None:  # and runs with a fixed prior, from before its schedule
            del config["advice_coef_final"]
        if config["agent_index"]:
            del config["agent_index"]
        if not config["peer_pool"]:  # and runs without the pool, from before it existed
            del config["peer_pool"]
        return {"scenario_sha256": self.scenario.sha256, "seed": self.seed, "config": config}

    def state_dict(self) -> dict:
        return {
            "policy": self.policy.state_dict(), "critic": self.critic.state_dict(),
            "optimizer": self.optimizer.state_dict(), "rng": numpy_state(self.rng),
            "torch_gen": self.torch_gen.get_state(), "obs_rms": self.obs_rms.state_dict(),
            "ret_rms": self.ret_rms.state_dict(), "running_return": torch.from_numpy(self.running_return.copy()),
            "obs": torch.from_numpy(self.obs.copy()), "uav_steps": self.uav_steps,
            **({"memory": torch.from_numpy(self.memory.copy()), "starts": torch.from_numpy(self.starts.copy())}
               if self.recurrent else {}),
        }

    def load_state_dict(self, state: dict, env: SearchEnv) -> None:
        self.policy.load_state_dict(state["policy"])
        self.critic.load_state_dict(state["critic"])
        self.optimizer.load_state_dict(state["optimizer"])
        restore_numpy_state(self.rng, state["rng"])
        self.torch_gen.set_state(state["torch_gen"])
        self.obs_rms.load_state_dict(state["obs_rms"])
        self.ret_rms.load_state_dict(state["ret_rms"])
        self.running_return = state["running_return"].numpy().copy()
        self.obs = state["obs"].numpy().copy()
        self.uav_steps = int(state["uav_steps"])
        if self.recurrent:
            self.memory, self.starts = state["memory"].numpy().copy(), state["starts"].numpy().copy()
        self.env = env
        if self.expert is not None and (self.imitating or self.handing_over):
            # the baselines keep their plans in memory, not in the checkpoint: they plan again from
            # here, so a run resumed while the expert flies differs from an unbroken one until PPO takes over
            log.warning("resumed while %s flies: the expert plans again from the restored worlds",
                        self.config.imitate)
            self.expert.reset(env)

    def export(self) -> ExportedPolicy:
        if self.config.normalize_obs:
            mean, std, clip = self.obs_rms.mean, self.obs_rms.std, self.obs_rms.clip
        else:
            mean, std, clip = np.zeros(self.spec.obs_dim), np.ones(self.spec.obs_dim), 1e9
        mean, std = mean.copy(), std.copy()
        if isinstance(self.policy, RecurrentPolicyNet):  # self.recurrent
            mean[self._raw_cols], std[self._raw_cols] = 0.0, 1.0
            return ExportedPolicy(self.spec, export_recurrent_arrays(self.policy), mean, std, clip)
        return ExportedPolicy(self.spec, export_arrays(self.policy), mean, std, clip)

    @property
    def imitating(self) -> bool:
        """Whether the coming iteration imitates the expert (``config.imitate``) rather than
        running PPO: the first ``config.imitate_uav_steps`` UAV-steps."""
        return self.expert is not None and self.uav_steps < self.config.imitate_uav_steps

    @property
    def handing_over(self) -> bool:
        """Whether the coming iteration is in the gradual hand-over from the expert to the
        policy (``config.imitate_handover_uav_steps``, the module docstring)."""
        cfg = self.config
        return (self.expert is not None and not self.imitating
                and self.uav_steps < cfg.imitate_uav_steps + cfg.imitate_handover_uav_steps)

    def _expert_steps(self) -> int:
        """``h``: the expert flies the steps of each episode before this one (the module docstring)."""
        if self.imitating:
            return self.env.scenario.episode.max_steps + 1
        cfg = self.config
        left = 1.0 - (self.uav_steps - cfg.imitate_uav_steps) / cfg.imitate_handover_uav_steps
        return int(np.ceil(self.env.scenario.episode.time_limit_steps * left))

    # ------------------------------------------------------------------ rollout
    def _normalized(self, obs: np.ndarray, update: bool) -> np.ndarray:
        if not self.config.normalize_obs:
            return obs.astype(np.float32)
        if update:
            self.obs_rms.update(obs)
        out = self.obs_rms.normalize(obs)
        if self.recurrent:  # the peer slots as they are (mean 0, std 1 in the artifact)
            clip = self.obs_rms.clip
            out[..., self._raw_cols] = np.clip(obs[..., self._raw_cols].astype(np.float64), -clip, clip)
        return out

    def _act(self, obs_t: torch.Tensor, acting: ActingNet | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """-> actions, log-probabilities (E, U) float32, values (E, U) float32, all numpy. A
        recurrent policy acts from ``self.memory`` and leaves its next state there. In inference
        mode (no autograd bookkeeping); ``acting``: the policy and critic fused for this rollout."""
        with torch.inference_mode():
            if isinstance(self.policy, RecurrentPolicyNet):  # self.recurrent
                out, memory = self.policy.step(obs_t, to_tensor(self.memory, self.device))
                self.memory = memory.cpu().numpy()
                values_t = self.critic(obs_t)
            elif acting is not None:
                out, values_t = acting(obs_t)
            else:
                out, values_t = self.policy(obs_t), self.critic(obs_t)
            values = values_t.cpu().numpy()
            if self.discrete:
                log_probs = torch.log_softmax(out, dim=-1).cpu().numpy()
                actions = sample_discrete(np.exp(log_probs.astype(np.float64)), self.rng)
                logp = np.take_along_axis(log_probs, actions[..., None], axis=-1)[..., 0]
                return actions, logp, values
            dist = self.policy.distribution_of(out)
            noise = self.rng.standard_normal(out.shape).astype(np.float32)
            normal = cast(torch.distributions.Independent, dist).base_dist  # continuous: Independent(Normal)
            actions_t = out + cast(torch.distributions.Normal, normal).scale * torch.as_tensor(noise, device=out.device)
            return actions_t.cpu().numpy(), dist.log_prob(actions_t).cpu().numpy(), values

    def _scale_reward(self, reward: np.ndarray, active: np.ndarray, uav_done: np.ndarray) -> np.ndarray:
        if not self.config.scale_rewards:
            return reward.astype(np.float64)
        self.running_return = self.running_return * self.gamma + reward
        if active.any():
            self.ret_rms.update(self.running_return[active].reshape(-1, 1))
        self.running_return[uav_done] = 0.0
        return reward / float(self.ret_rms.std[0])

    def _rollout(self) -> tuple[dict[str, np.ndarray], list[dict]]:
        """``n_steps`` in every env with the current networks: the buffer (T, E, U, ...) float32
        (bool masks, int64 discrete actions) with GAE's advantages and returns, and the
        ``info["episode"]`` dicts of the episodes it finished. Acts on one torch thread."""
        with self.phases.phase("rollout"), torch_threads(1):
            return self._collect()

    def _collect(self) -> tuple[dict[str, np.ndarray], list[dict]]:
        cfg, E, U = self.config, self.env.n_envs, self.env.n_uav
        T = cfg.n_steps
        buf = {
            "obs": np.zeros((T, E, U, self.spec.obs_dim), np.float32),
            "actions": np.zeros((T, E, U) if self.discrete else (T, E, U, 3),
                                np.int64 if self.discrete else np.float32),
            "logp": np.zeros((T, E, U), np.float32), "values": np.zeros((T, E, U), np.float32),
            "rewards": np.zeros((T, E, U), np.float32),
            "dones": np.zeros((T, E, U), bool), "mask": np.zeros((T, E, U), bool),
            "memory": np.zeros((T, E, U, self.spec.state_dim), np.float32), "starts": np.zeros((T, E, U), bool),
        }
        episodes = []
        expert = self.expert if self.imitating or self.handing_over else None
        if expert is not None:
            buf["expert"] = np.zeros((T, E, U), bool)
            expert_steps = self._expert_steps()
        advice = self.env.advice if isinstance(self.env, AdvisedEnv) and cfg.advice_coef > 0 else None
        if advice is not None:
            buf["advice"] = np.zeros_like(buf["actions"])
        acting = None
        if isinstance(self.policy, PolicyNet) and ActingNet.fits(self.policy, self.critic):
            acting = ActingNet(self.policy, self.critic)
        for t in range(T):
            buf["memory"][t], buf["starts"][t] = self.memory, self.starts
            if advice is not None:  # the advisor's actions in this step's observation
                buf["advice"][t] = advice.last_actions
            obs_n = self._normalized(self.obs, update=True)
            actions, logp, values = self._act(to_tensor(obs_n, self.device), acting)
            if expert is not None:  # the expert flies its share; the policy's own state still follows (GRU)
                labels = np.asarray(expert.act(self.env, self.obs))
                flies = np.broadcast_to((self.env.state.step < expert_steps)[:, None], (E, U))
                actions = np.where(flies if self.discrete else flies[..., None], labels, actions)
                buf["expert"][t] = flies
            with self.phases.phase("env"):
                self.obs, reward, terminated, truncated, info = self.env.step(actions)
            active = info["active"]
            uav_done = (terminated | truncated)[:, None] | ~self.env.state.uav_active
            buf["obs"][t], buf["actions"][t], buf["logp"][t], buf["values"][t] = obs_n, actions, logp, values
            reward = blend_team_reward(reward, active, cfg.team_reward)
            buf["rewards"][t] = self._scale_reward(reward, active, uav_done)
            buf["dones"][t], buf["mask"][t] = uav_done, active
            self.starts = np.broadcast_to((terminated | truncated)[:, None], (E, U)).copy()
            self.memory = reset_where(self.memory, self.starts)
            if "episode" in info:
                episodes.append(info["episode"])
        with torch.inference_mode():
            last = self.critic(to_tensor(self._normalized(self.obs, update=False), self.device)).cpu().numpy()
        advantages, returns = gae(buf["rewards"], buf["values"], buf["dones"], last, self.gamma, cfg.lam)
        buf["advantages"], buf["returns"] = advantages.astype(np.float32), returns.astype(np.float32)
        return buf, episodes

    # ------------------------------------------------------------------ update
    def _schedule(self) -> tuple[float, LossWeights]:
        """(learning rate, the loss terms' weights) for the coming update."""
        cfg = self.config
        if cfg.anneal_uav_steps is None:
            return cfg.lr, LossWeights(cfg.ent_coef, cfg.advice_coef)
        frac = min(1.0, self.uav_steps / cfg.anneal_uav_steps)

        def towards(start: float, final: float | None) -> float:
            return start if final is None else start + (final - start) * frac

        return cfg.lr * (1.0 - 0.95 * frac), LossWeights(towards(cfg.ent_coef, cfg.ent_coef_final),
                                                         towards(cfg.advice_coef, cfg.advice_coef_final))

    def _minibatch_backward(self, tensors: dict[str, torch.Tensor], idx: torch.Tensor,
                            weights: LossWeights, pool: ThreadPoolExecutor | None = None) -> dict[str, float]:
        """Set the parameters' ``.grad`` to the gradient of one minibatch's loss (the rows, or for
        a recurrent policy the envs, ``idx`` of the rollout ``tensors``); return its losses.

        The advantages are normalised over the whole minibatch, then its samples go through the
        networks in chunks (:meth:`_chunks`), each chunk's loss divided by the whole minibatch's
        sample count, so the chunks' gradients sum to the minibatch's. ``pool``: threads that
        evaluate chunks at once. The chunks' gradients are summed in chunk order whatever the
        threads, so the result does not depend on their number or timing.
        """
        axis = 1 if self.recurrent else 0
        mask = tensors["mask"].index_select(axis, idx)
        sel = tensors["advantages"].index_select(axis, idx)[mask]
        adv_mean, adv_std = (sel.mean(), sel.std() + 1e-8) if sel.numel() > 1 else (0.0, 1.0)
        count = mask.sum().to(torch.float32).clamp_min(1.0)
        params = [*self.policy.parameters(), *self.critic.parameters()]

        def chunk(part: torch.Tensor) -> tuple[tuple[torch.Tensor | None, ...], dict[str, float]]:
            return self._chunk_gradient(tensors, part, params, (adv_mean, adv_std, count), weights)

        parts = self._chunks(idx)
        results = list(pool.map(chunk, parts)) if pool is not None and len(parts) > 1 else [chunk(p) for p in parts]
        for i, param in enumerate(params):
            total: torch.Tensor | None = None
            for grads, _ in results:
                grad = grads[i]
                if grad is not None:
                    total = grad if total is None else total + grad
            param.grad = total
        return {key: sum(losses[key] for _, losses in results) for key in results[0][1]}

    def _chunk_gradient(self, tensors: dict[str, torch.Tensor], part: torch.Tensor, params: list[torch.nn.Parameter],
                        norm: tuple[torch.Tensor | float, torch.Tensor | float, torch.Tensor],
                        weights: LossWeights) -> tuple[tuple[torch.Tensor | None, ...], dict[str, float]]:
        """One chunk's share of its minibatch's loss: the gradient of each of ``params`` (None
        where it plays no part) and the loss terms. ``norm``: the minibatch's advantage mean and
        standard deviation, and its sample count."""
        cfg = self.config
        adv_mean, adv_std, count = norm
        mb = {k: v.index_select(1 if self.recurrent else 0, part) for k, v in tensors.items()}
        chunk_mask = mb["mask"]
        adv = (mb["advantages"] - adv_mean) / adv_std
        dist, values = self._distribution_and_values(mb)
        log_prob = dist.log_prob(mb["actions"])
        if "expert" in mb:  # the expert's actions are learnt, the policy's own improved by PPO
            expert = mb["expert"]
            pg = imitation_loss(log_prob, chunk_mask & expert, count) \
                + ppo_clip_loss(log_prob, mb["logp"], adv, cfg.clip, chunk_mask & ~expert, count)
        else:
            pg = ppo_clip_loss(log_prob, mb["logp"], adv, cfg.clip, chunk_mask, count)
        if "advice" in mb:  # the prior toward the advisor's actions, on every decision
            pg = pg + weights.advice * imitation_loss(dist.log_prob(mb["advice"]), chunk_mask, count)
        vl = value_loss(values, mb["returns"], chunk_mask, count)
        ent = entropy_bonus(dist.entropy(), chunk_mask, count)
        loss = pg + cfg.vf_coef * vl - weights.entropy * ent
        grads = torch.autograd.grad(loss, params, allow_unused=True)
        with torch.no_grad():
            kl = torch.where(chunk_mask, mb["logp"] - log_prob, log_prob.new_zeros(())).sum() / count
        losses = {"policy_loss": pg.item(), "value_loss": vl.item(), "entropy": ent.item(), "loss": loss.item(),
                  "approx_kl": kl.item()}
        return grads, losses

    def _chunks(self, idx: torch.Tensor) -> list[torch.Tensor]:
        """A minibatch's index set cut into the parts evaluated together: pieces of about
        ``update_chunk_samples`` samples (rows x UAVs) for the memoryless update, or the whole set
        (a recurrent minibatch of whole sequences, or ``update_chunk_samples`` None)."""
        if self.recurrent or self.update_chunk_samples is None:
            return [idx]
        rows = max(1, self.update_chunk_samples // self.env.n_uav)
        return list(idx.split(rows))

    def _distribution_and_values(self, mb: dict[str, torch.Tensor]) -> tuple[torch.distributions.Distribution,
                                                                             torch.Tensor]:
        """The policy's distribution and the critic's values over a minibatch: rows (N, U, D),
        or for a recurrent policy whole sequences (T, b, U, D) replayed from their first state."""
        obs = mb["obs"]
        if not isinstance(self.policy, RecurrentPolicyNet):  # not self.recurrent
            return self.policy.distribution(obs), self.critic(obs)
        out = self.policy.unroll(obs, mb["memory"][0], mb["starts"])
        values = self.critic(obs.reshape(-1, *obs.shape[2:])).reshape(obs.shape[:3])
        return self.policy.distribution_of(out), values

    def _rollout_tensors(self, buf: dict[str, np.ndarray]) -> dict[str, torch.Tensor]:
        """The rollout as tensors (float32, on the device; no copy on the CPU): rows of the
        flattened (T*E) axis, or for a recurrent policy kept as sequences (T, E, ...) with their
        stored states and episode starts."""
        keys: tuple[str, ...] = ("obs", "actions", "logp", "advantages", "returns", "mask")
        if "expert" in buf:  # imitation and hand-over: which decisions the expert flew
            keys += ("expert",)
        if "advice" in buf:  # the advisor's actions, for the advice prior (config.advice_coef)
            keys += ("advice",)
        if self.recurrent:
            tensors = {k: to_tensor(buf[k], self.device) for k in (*keys, "memory", "starts")}
        else:
            tensors = {k: to_tensor(buf[k].reshape(-1, *buf[k].shape[2:]), self.device) for k in keys}
        for k in ("logp", "advantages", "returns"):
            tensors[k] = tensors[k].float()
        return tensors

    def _epoch_batches(self, n_rows: int) -> list[torch.Tensor]:
        """One epoch's minibatch index sets: shuffled rows, or for a recurrent policy sets of
        whole envs (the axis 1 of (T, E, ...))."""
        if self.recurrent:  # n_rows envs: this trainer's, or every Ray worker's (policy.train.ray_rollout)
            return env_minibatches(n_rows, self.config.minibatches, self.torch_gen)
        size = max(1, n_rows // self.config.minibatches)
        order = torch.randperm(n_rows, generator=self.torch_gen)
        return [order[start:start + size] for start in range(0, n_rows - size + 1, size)]

    def _update(self, buf: dict[str, np.ndarray]) -> dict[str, float]:
        """``epochs`` passes of minibatch PPO over the rollout ``buf``; the mean losses."""
        with self.phases.phase("update"):
            return self._learn(buf)

    def _learn(self, buf: dict[str, np.ndarray]) -> dict[str, float]:
        cfg = self.config
        logs: dict[str, list[float]] = {}
        lr, weights = self._schedule()
        for group in self.optimizer.param_groups:
            group["lr"] = lr
        axis = 1 if self.recurrent else 0
        tensors = self._rollout_tensors(buf)
        params = [*self.policy.parameters(), *self.critic.parameters()]
        chunk_threads = self.update_threads if not self.recurrent and self.update_chunk_samples is not None else 1
        with ExitStack() as stack:
            pool = None
            if chunk_threads > 1:  # the threads share out the chunks; torch's own threads would compete
                stack.enter_context(torch_threads(1))
                pool = stack.enter_context(ThreadPoolExecutor(chunk_threads, thread_name_prefix="ppo-update"))
            for _ in range(cfg.epochs):
                for idx in self._epoch_batches(tensors["obs"].shape[axis]):
                    self.optimizer.zero_grad(set_to_none=True)
                    info = self._minibatch_backward(tensors, idx.to(self.device), weights, pool)
                    torch.nn.utils.clip_grad_norm_(params, cfg.max_grad_norm)
                    self.optimizer.step()
                    for k, v in info.items():
                        logs.setdefault(k, []).append(v)
        return {k: float(np.mean(v)) for k, v in logs.items()}

    def iterate(self) -> IterationResult:
        """One rollout of ``n_steps`` in every env, then ``epochs`` passes of minibatch PPO (of
        imitation while :attr:`imitating`)."""
        was_imitating, was_handing_over = self.imitating, self.handing_over
        buf, episodes = self._rollout()
        losses = self._update(buf)
        uav_steps = self.config.n_steps * self.env.n_envs * self.env.n_uav
        self.uav_steps += uav_steps
        if was_imitating and not self.imitating:
            log.info("imitation of %s ends at %d UAV-steps: %s", self.config.imitate, self.uav_steps,
                     "the hand-over starts" if self.handing_over else "PPO from here")
        if was_handing_over and not self.handing_over:
            log.info("hand-over from %s ends at %d UAV-steps: PPO from here", self.config.imitate, self.uav_steps)
        return IterationResult(episodes=concat_episodes(episodes), uav_steps=uav_steps, losses=losses)

    # ------------------------------------------------------------------ the seam Ray workers share
    def collect_rollout(self) -> tuple[dict[str, np.ndarray], list[dict]]:
        """One rollout of ``n_steps`` in this trainer's envs with its current networks and running
        statistics (updated as it goes): the buffer, arrays (T, E, U, ...) with advantages and
        returns, and the ``info["episode"]`` dicts of the episodes it finished. The very rollout
        :meth:`iterate` runs, and the one each Ray worker runs (:mod:`policy.train.ray_rollout`)."""
        return self._rollout()

    def update_from(self, buf: dict[str, np.ndarray]) -> dict[str, float]:
        """``epochs`` passes of minibatch PPO over a rollout buffer (its env axis may hold several
        workers' envs, joined in worker order); returns the mean losses."""
        return self._update(buf)
