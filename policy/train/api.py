"""Train a policy from a :class:`~policy.train.config.TrainConfig`: the one function the
``swarmsearch train`` command, ``swarmsearch bench train`` and scripts call.

    from policy.train.api import train
    from policy.train.config import TrainConfig

    result = train(TrainConfig(scenario="paper", out=Path("runs/paper"), uav_steps=5_000_000),
                   clock=time.perf_counter)
    result.artifact_path          # runs/paper/policy.npz, evaluated on result.evaluation

The run folder's files are those of :mod:`policy.train.loop`. Time comes from the injected
``clock`` (monotonic seconds); this module never reads the wall clock itself.

With ``TrainConfig.ray`` set, rollouts are collected by Ray actors
(:mod:`policy.train.ray_rollout`) on the Ray this process is connected to: connect first
(``ray.init``, or :func:`sitl_bridge.commands.ray_options.ray_cluster`, which ``swarmsearch
train --ray`` uses and which checks the address and the worker count).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from policy.train.base import resolve_device
from policy.train.config import TrainConfig
from policy.train.loop import RunSetup, run_training
from policy.train.paper_algorithm import PaperConfig, PaperTrainer
from policy.train.phases import PhaseTimes
from policy.train.ppo import PPOConfig, PPOTrainer
from sim.scenario import Scenario, load_scenario

Progress = Callable[[dict], None]

#: algorithm name (``TrainConfig.algo``, :data:`policy.train.config.ALGOS`) -> (trainer, its config class).
TRAINERS: dict[str, tuple[type[PPOTrainer] | type[PaperTrainer], type[PPOConfig] | type[PaperConfig]]] = {
    "ppo": (PPOTrainer, PPOConfig),
    "paper": (PaperTrainer, PaperConfig),
}


@dataclass(frozen=True)
class TrainResult:
    """How a run ended: its folder, the artifact, and the figures of its summary.json.

    ``training``: iterations, episodes, uav_steps, wall_s, uav_steps_per_s, stopped_because,
    ``reached_0.99_in_training`` (null when never) and the versions; ``evaluation``: the greedy
    evaluation of the artifact (success_rate, success_ci95, collisions_per_episode, ...;
    empty with ``eval_episodes = 0``); ``evaluation_sampled``: the same with sampled actions;
    ``recommended_mode``: the better of the two (``greedy`` or ``sampled``), stored in the artifact.
    """

    run_dir: Path
    artifact_path: Path
    stopped_because: str
    training: dict[str, Any]
    evaluation: dict[str, Any]
    evaluation_sampled: dict[str, Any] = field(default_factory=dict)
    recommended_mode: str = "greedy"

    @classmethod
    def from_summary(cls, run_dir: Path, summary: dict[str, Any]) -> TrainResult:
        return cls(run_dir=Path(run_dir), artifact_path=Path(summary["policy"]),
                   stopped_because=summary["stopped_because"], training=summary["training"],
                   evaluation=summary["evaluation"], evaluation_sampled=summary.get("evaluation_sampled", {}),
                   recommended_mode=summary.get("recommended_mode", "greedy"))

    def summary(self) -> dict[str, Any]:
        """The content of summary.json."""
        return {"stopped_because": self.stopped_because, "training": self.training,
                "evaluation": self.evaluation, "evaluation_sampled": self.evaluation_sampled,
                "recommended_mode": self.recommended_mode, "policy": str(self.artifact_path)}


def trainer_config(config: TrainConfig) -> PPOConfig | PaperConfig:
    """The algorithm's hyper-parameters: its own defaults, replaced by those ``config`` gives."""
    _, config_cls = TRAINERS[config.algo]
    return config_cls(**config.hyper_parameters())


def train(config: TrainConfig, *, clock: Callable[[], float], progress: Progress | None = None,
          phases: PhaseTimes | None = None) -> TrainResult:
    """Run the training ``config`` describes in ``config.out`` (resuming it with
    ``config.resume``); ``progress`` gets each iteration's metrics.csv row (a dict); ``phases``
    (with a clock) is given the seconds the trainer spends stepping the env, acting and updating."""
    torch.set_num_threads(config.threads)
    scenario = load_scenario(config.scenario)
    device = resolve_device(config.device)
    command = config.command if config.command is not None else f"swarmsearch train {config.scenario} (API)"
    setup = RunSetup(run_dir=config.out, scenario=scenario, command=command, seed=config.seed, device=str(device),
                     eval_episodes=config.eval_episodes, checkpoint_every_s=config.checkpoint_every_s)
    if config.ray is not None:
        return _train_on_ray(config, scenario, device, setup, clock, progress)
    trainer_cls, _ = TRAINERS[config.algo]
    # TRAINERS pairs each trainer with its own config class, a pairing the union types cannot express
    trainer = trainer_cls(scenario, trainer_config(config), seed=config.seed, device=device)  # type: ignore[arg-type]
    if phases is not None:
        trainer.phases = phases
    summary = run_training(trainer, setup, config.budget(), clock=clock, resume=config.resume, on_progress=progress)
    return TrainResult.from_summary(config.out, summary)


def _train_on_ray(config: TrainConfig, scenario: Scenario, device: torch.device, setup: RunSetup,
                  clock: Callable[[], float], progress: Progress | None) -> TrainResult:
    """The run on Ray rollout workers (PPO only; :class:`TrainConfig` refuses the others)."""
    from policy.train.ray_rollout import RayPPOTrainer, cluster_cpus

    ppo_config = trainer_config(config)
    assert isinstance(ppo_config, PPOConfig)  # TrainConfig allows --ray with --algo ppo only
    workers = config.ray_workers if config.ray_workers is not None else cluster_cpus()
    trainer = RayPPOTrainer(scenario, ppo_config, seed=config.seed, device=device, workers=workers, clock=clock)
    try:
        setup.ray_figures = lambda: {"address": config.ray, **trainer.figures()}
        summary = run_training(trainer, setup, config.budget(), clock=clock, resume=config.resume,
                               on_progress=progress)
    finally:
        trainer.close()
    return TrainResult.from_summary(config.out, summary)
