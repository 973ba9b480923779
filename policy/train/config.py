"""What one training run is asked to do: :class:`TrainConfig`, every option of ``swarmsearch
train`` as a typed, frozen value with its default, checked when it is made.

Torch-free: the command line builds and validates one before anything heavy is imported;
:func:`policy.train.api.train` runs it. ``None`` in a hyper-parameter means "the algorithm's
own default" (:class:`policy.train.ppo.PPOConfig`, :class:`policy.train.paper_algorithm.PaperConfig`);
the budget defaults per algorithm are :data:`DEFAULT_EPISODES` and :data:`DEFAULT_UAV_STEPS`.
A value out of range, or an option of the other algorithm, is a ``ValueError`` that names the
option as the command line spells it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from policy.advice import ADVISORS
from policy.train.budget import Budget

ALGOS = ("ppo", "paper")
#: The episode budget when none is given: the paper's 10^6 for Algorithm 1, none for PPO.
DEFAULT_EPISODES = {"paper": 1_000_000, "ppo": None}
#: The UAV-step budget when none is given: none for Algorithm 1, 20 M for PPO.
DEFAULT_UAV_STEPS = {"paper": None, "ppo": 20_000_000}

#: Hyper-parameters only one algorithm reads (giving one to the other is an error).
PPO_ONLY = ("n_steps", "epochs", "minibatches", "ent_coef", "ent_coef_final", "anneal_uav_steps",
            "central_critic", "team_reward", "memory", "imitate", "imitate_uav_steps", "imitate_handover_uav_steps",
            "advisor", "advice_coef", "advice_coef_final", "agent_index", "peer_pool")
#: ``--imitate`` experts: the scripted baselines a PPO run may start by imitating (policy.baselines)
IMITATE_CHOICES = ("lawnmower", "greedy-frontier", "bayes-search", "herding-sweep", "drift-sweep", "pooled-sweep")
#: ``--imitate-uav-steps`` when only ``--imitate`` is given
DEFAULT_IMITATE_UAV_STEPS = 5_000_000
#: ``--memory`` values: none (the memoryless MLP) or gru (the recurrent actor, policy.train.recurrent)
MEMORY_CHOICES = ("none", "gru")
PAPER_ONLY = ("epsilon_decay_episodes", "stop_threshold", "stop_window")

#: field name -> the command-line option, for error messages.
OPTION_NAMES = {"anneal_uav_steps": "--anneal", "agent_index": "--no-agent-index",
                "imitate_handover_uav_steps": "--imitate-handover", "checkpoint_every_s": "--checkpoint-every",
                "use_stopping_rule": "--no-stopping-rule"}


def option_name(field_name: str) -> str:
    """The ``swarmsearch train`` option of a :class:`TrainConfig` field (``n_envs`` -> ``--n-envs``)."""
    return OPTION_NAMES.get(field_name, "--" + field_name.replace("_", "-"))


def _positive(value: float) -> bool:
    return value > 0


def _non_negative(value: float) -> bool:
    return value >= 0


def _unit_interval(value: float) -> bool:
    return 0 <= value <= 1


def _rate(value: float) -> bool:
    return 0 < value <= 1


#: field -> (check, what the check requires), for every numeric option that has a range.
_RANGES: dict[str, tuple[Callable[[float], bool], str]] = {
    "seed": (_non_negative, ">= 0"),
    "threads": (_positive, ">= 1"),
    "episodes": (_positive, ">= 1"),
    "uav_steps": (_positive, ">= 1"),
    "max_seconds": (_positive, "> 0"),
    "stop_at_success": (_rate, "in (0, 1]"),
    "n_envs": (_positive, ">= 1"),
    "lr": (_positive, "> 0"),
    "gamma": (_rate, "in (0, 1]"),
    "n_steps": (_positive, ">= 1"),
    "epochs": (_positive, ">= 1"),
    "minibatches": (_positive, ">= 1"),
    "ent_coef": (_non_negative, ">= 0"),
    "ent_coef_final": (_non_negative, ">= 0"),
    "anneal_uav_steps": (_positive, ">= 1"),
    "team_reward": (_unit_interval, "in [0, 1]"),
    "advice_coef": (_non_negative, ">= 0"),
    "advice_coef_final": (_non_negative, ">= 0"),
    "epsilon_decay_episodes": (_positive, "> 0"),
    "stop_threshold": (_positive, "> 0"),
    "stop_window": (_positive, ">= 1"),
    "eval_episodes": (_non_negative, ">= 0"),
    "checkpoint_every_s": (_non_negative, ">= 0"),
    "ray_workers": (_positive, ">= 1"),
    "imitate_uav_steps": (_positive, ">= 1"),
    "imitate_handover_uav_steps": (_positive, ">= 1"),
}
_INTEGERS = ("seed", "threads", "episodes", "uav_steps", "n_envs", "n_steps", "epochs", "minibatches",
             "anneal_uav_steps", "stop_window", "eval_episodes", "ray_workers", "imitate_uav_steps",
             "imitate_handover_uav_steps")
#: ``--device`` values (``cuda:N`` picks one of several GPUs)
DEVICE_CHOICES = ("auto", "cpu", "cuda")
#: ``--ray`` without an address: start a Ray instance on this machine
RAY_LOCAL = "local"


@dataclass(frozen=True)
class TrainConfig:
    """One training run (every option of ``swarmsearch train``; see its ``--help``).

    scenario: a shipped scenario name or the path of a .toml file. out: the run folder.
    Budgets (the first reached ends training): ``episodes``, ``uav_steps`` (UAV-steps are
    envs x UAVs x steps), ``max_seconds`` (wall clock, s), ``stop_at_success`` (the last 1000
    training episodes reach this success rate without a collision), and the paper's variance
    rule unless ``use_stopping_rule`` is False. ``hidden`` is the hidden layer sizes.
    ``command`` is what run.json records as the command (None: ``swarmsearch train SCENARIO
    (API)``). ``checkpoint_every_s`` is seconds of wall clock between checkpoints.
    ``memory`` (PPO): None or ``"none"`` for the memoryless MLP, ``"gru"`` for the recurrent,
    team-size-independent actor. ``imitate`` (PPO): a scripted baseline whose actions the policy
    learns first (behaviour cloning, its critic fitted to the expert's returns), for
    ``imitate_uav_steps`` UAV-steps (:data:`DEFAULT_IMITATE_UAV_STEPS` when only ``imitate`` is
    given), before PPO improves on it; ``imitate_handover_uav_steps``: UAV-steps of a gradual
    hand-over after it (the expert flies a shrinking first part of each episode; None: at once).
    ``advisor`` (PPO): a scripted baseline whose action for each UAV joins its observation
    (:mod:`policy.advice`), in training and wherever the policy flies after; ``advice_coef``:
    the weight of the cross-entropy to the advisor's actions in PPO's loss, annealed to
    ``advice_coef_final`` over ``anneal_uav_steps`` when both are given. ``agent_index``
    (PPO, memoryless): False trains a policy without the one-hot agent index (any team size).
    ``peer_pool`` (PPO): the observation is followed by the team pooled over every received peer
    (:mod:`sim.peer_pool`), in training and wherever the policy flies after.
    ``device``: where the learner runs (``auto``: CUDA when torch
    sees a GPU; the envs always run on the CPU). ``ray`` (PPO): None trains in this process;
    otherwise rollout workers run as Ray actors (:mod:`policy.train.ray_rollout`) on the cluster
    named by the address (:data:`RAY_LOCAL`: a Ray instance on this machine, ``auto`` or
    ``HOST:PORT``: a running cluster), ``ray_workers`` of them (None: one per CPU of the cluster).
    """

    scenario: str
    out: Path
    algo: str = "ppo"
    seed: int = 0
    resume: bool = False
    device: str = "auto"
    threads: int = 1
    # budget
    episodes: int | None = None
    uav_steps: int | None = None
    max_seconds: float | None = None
    stop_at_success: float | None = None
    use_stopping_rule: bool = True
    # hyper-parameters shared by both algorithms (None: the algorithm's default)
    n_envs: int | None = None
    lr: float | None = None
    hidden: tuple[int, ...] | None = None
    gamma: float | None = None
    # PPO only
    n_steps: int | None = None
    epochs: int | None = None
    minibatches: int | None = None
    ent_coef: float | None = None
    ent_coef_final: float | None = None
    anneal_uav_steps: int | None = None
    central_critic: bool = False
    team_reward: float | None = None
    memory: str | None = None
    imitate: str | None = None
    imitate_uav_steps: int | None = None
    imitate_handover_uav_steps: int | None = None
    advisor: str | None = None
    advice_coef: float | None = None
    advice_coef_final: float | None = None
    agent_index: bool | None = None
    peer_pool: bool = False
    # Algorithm 1 only
    epsilon_decay_episodes: float | None = None
    stop_threshold: float | None = None
    stop_window: int | None = None
    # the run
    ablate_avoidance: bool = False
    eval_episodes: int = 1000
    checkpoint_every_s: float = 30.0
    command: str | None = None
    # distributed rollouts (ppo)
    ray: str | None = None
    ray_workers: int | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "scenario", str(self.scenario))
        object.__setattr__(self, "out", Path(self.out))
        if self.hidden is not None:
            object.__setattr__(self, "hidden", tuple(self.hidden))
        _validate(self)

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))

    def budget(self) -> Budget:
        """The stopping budget, with the algorithm's defaults where none was given."""
        return Budget(
            max_episodes=self.episodes if self.episodes is not None else DEFAULT_EPISODES[self.algo],
            max_uav_steps=self.uav_steps if self.uav_steps is not None else DEFAULT_UAV_STEPS[self.algo],
            max_seconds=self.max_seconds, stop_at_success=self.stop_at_success,
            use_stopping_rule=self.use_stopping_rule)

    def hyper_parameters(self) -> dict[str, Any]:
        """The hyper-parameters given (not None) for this algorithm, by the trainer config's
        field names (``PPOConfig`` or ``PaperConfig``)."""
        names: tuple[str, ...] = ("n_envs", "lr", "hidden", "gamma", "ablate_avoidance")
        names += PPO_ONLY if self.algo == "ppo" else PAPER_ONLY
        given = {name: getattr(self, name) for name in names if getattr(self, name) is not None}
        if self.imitate is not None and self.imitate_uav_steps is None:
            given["imitate_uav_steps"] = DEFAULT_IMITATE_UAV_STEPS
        return given


def _validate(config: TrainConfig) -> None:
    if config.algo not in ALGOS:
        raise ValueError(f"--algo must be one of {', '.join(ALGOS)}, got {config.algo!r}")
    if not config.scenario:
        raise ValueError("--scenario is required")
    for name in _INTEGERS:
        value = getattr(config, name)
        if value is not None and (isinstance(value, bool) or not isinstance(value, int)):
            raise ValueError(f"{option_name(name)} takes a whole number, got {value!r}")
    for name, (check, requirement) in _RANGES.items():
        value = getattr(config, name)
        if value is None:
            continue
        if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value) \
                or not check(value):
            raise ValueError(f"{option_name(name)} must be {requirement}, got {value!r}")
    if config.hidden is not None and (not config.hidden or any(
            isinstance(size, bool) or not isinstance(size, int) or size < 1 for size in config.hidden)):
        raise ValueError(f"--hidden sizes must be positive whole numbers, got {config.hidden!r}")
    if config.device not in DEVICE_CHOICES and not (config.device.startswith("cuda:")
                                                    and config.device[5:].isdigit()):
        raise ValueError(f"--device must be one of {', '.join(DEVICE_CHOICES)} (or cuda:N), got {config.device!r}")
    if config.ray is not None and not config.ray.strip():
        raise ValueError("--ray takes a cluster address (HOST:PORT or auto), or nothing for a local instance")
    if config.ray_workers is not None and config.ray is None:
        raise ValueError("--ray-workers needs --ray")
    if config.ray is not None and config.algo != "ppo":
        raise ValueError(f"--ray trains --algo ppo only, not --algo {config.algo}")
    if config.imitate is not None and config.imitate not in IMITATE_CHOICES:
        raise ValueError(f"--imitate must be one of {', '.join(IMITATE_CHOICES)}, got {config.imitate!r}")
    if config.imitate_uav_steps is not None and config.imitate is None:
        raise ValueError("--imitate-uav-steps needs --imitate (the expert to imitate)")
    if config.imitate_handover_uav_steps is not None and config.imitate is None:
        raise ValueError("--imitate-handover needs --imitate (the expert to hand over from)")
    if config.imitate is not None and config.ray is not None:
        raise ValueError("--imitate runs in this process: it cannot be combined with --ray")
    if config.advisor is not None and config.advisor not in ADVISORS:
        raise ValueError(f"--advisor must be one of {', '.join(ADVISORS)}, got {config.advisor!r}")
    if config.advice_coef is not None and config.advisor is None:
        raise ValueError("--advice-coef needs --advisor (the baseline whose actions are the prior)")
    if config.advice_coef_final is not None and not config.advice_coef:
        raise ValueError("--advice-coef-final needs --advice-coef > 0 (the prior's weight to start from)")
    if config.advisor is not None and config.ray is not None:
        raise ValueError("--advisor runs in this process: it cannot be combined with --ray")
    if config.peer_pool and config.ray is not None:
        raise ValueError("--peer-pool is built in this process: it cannot be combined with --ray")
    if config.agent_index is False and config.memory == "gru":
        raise ValueError("--no-agent-index is for the memoryless policy: --memory gru never reads an agent index")
    if config.memory is not None and config.memory not in MEMORY_CHOICES:
        raise ValueError(f"--memory must be one of {', '.join(MEMORY_CHOICES)}, got {config.memory!r}")
    other = PAPER_ONLY if config.algo == "ppo" else PPO_ONLY
    given = [name for name in other if getattr(config, name) not in (None, False)
             or (name == "agent_index" and config.agent_index is False)]
    if given:
        owner = "paper" if config.algo == "ppo" else "ppo"
        raise ValueError(f"{option_name(given[0])} is an option of --algo {owner}, not --algo {config.algo}")
