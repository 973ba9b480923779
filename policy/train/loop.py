"""The training driver shared by every trainer: budgets, CSV logs, progress, checkpoints,
resume, and the final artifact with its evaluation figures.

Files in the run folder: ``run.json`` (what was asked), ``metrics.csv`` and ``blocks.csv``
(:mod:`policy.train.metrics_log`), ``checkpoint.pt`` (:mod:`policy.train.checkpoint`), ``policy.npz``
(:mod:`policy.runtime.artifact`) and ``summary.json`` (how it ended, evaluation figures).

Time comes from an injected ``clock`` (seconds, monotonic); this module never reads the
wall clock itself.
"""

from __future__ import annotations

import json
import logging
import math
import platform
from collections import deque
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from policy.atomic import atomic_write
from policy.rollout import evaluate_policy_file
from policy.runtime.artifact import save_artifact
from policy.train.budget import Budget
from policy.train.checkpoint import CHECKPOINT_NAME, load_checkpoint, save_checkpoint
from policy.train.episode_stats import BlockAverager, summarize
from policy.train.metrics_log import BLOCK_FIELDS, METRICS_FIELDS, CsvLog
from sim.scenario import Scenario

__all__ = ["Budget", "RunSetup", "run_training"]

log = logging.getLogger(__name__)
Clock = Callable[[], float]
MILESTONE_EPISODES = 1000


@dataclass
class RunSetup:
    """Where a run writes (``run_dir``), what it trains on, and how it records and evaluates:
    ``command`` goes into run.json and the artifact, ``eval_episodes`` greedy episodes from
    ``eval_seed`` score the final policy, a checkpoint is written every ``checkpoint_every_s``
    seconds of the injected clock. ``ray_figures``, for a run on Ray rollout workers, gives their
    figures (:meth:`policy.train.ray_rollout.RayPPOTrainer.figures`), recorded under ``ray`` in
    run.json and in summary.json's ``training``."""

    run_dir: Path
    scenario: Scenario
    command: str
    seed: int
    device: str = "cpu"
    eval_episodes: int = 1000
    eval_seed: int = 1_000_003
    checkpoint_every_s: float = 30.0
    ray_figures: Callable[[], dict] | None = None


class _LoopState:
    """Counters that survive a resume."""

    def __init__(self) -> None:
        self.iteration = 0
        self.episodes = 0
        self.uav_steps = 0
        self.elapsed_s = 0.0
        self.recent: deque[tuple[float, float]] = deque(maxlen=MILESTONE_EPISODES)
        self.milestone: dict | None = None
        self.blocks = BlockAverager(100)

    def state_dict(self) -> dict:
        return {"iteration": self.iteration, "episodes": self.episodes, "uav_steps": self.uav_steps,
                "elapsed_s": self.elapsed_s, "recent": [list(r) for r in self.recent],
                "milestone": json.dumps(self.milestone), "blocks": self.blocks.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        self.iteration, self.episodes = int(state["iteration"]), int(state["episodes"])
        self.uav_steps, self.elapsed_s = int(state["uav_steps"]), float(state["elapsed_s"])
        self.recent = deque((tuple(r) for r in state["recent"]), maxlen=MILESTONE_EPISODES)
        self.milestone = json.loads(state["milestone"])
        self.blocks.load_state_dict(state["blocks"])


def run_training(trainer: Any, setup: RunSetup, budget: Budget, clock: Clock, resume: bool = False,
                 on_progress: Callable[[dict], None] | None = None) -> dict:
    """Train until the budget ends; write the artifact and summary; return the summary."""
    run_dir = Path(setup.run_dir)
    ckpt_path = run_dir / CHECKPOINT_NAME
    state = _LoopState()
    if resume:
        payload = load_checkpoint(ckpt_path, algo=trainer.algo, identity=trainer.identity())
        trainer.load_state_dict(payload["trainer"], payload["env"])
        state.load_state_dict(payload["loop"])
        log.info("resumed %s at iteration %d (%d episodes)", run_dir, state.iteration, state.episodes)
    elif ckpt_path.exists() or (run_dir / "metrics.csv").exists():
        raise ValueError(f"{run_dir} already holds a training run; pass --resume to continue it "
                         "or choose another --out")
    run_dir.mkdir(parents=True, exist_ok=True)
    metrics, blocks = CsvLog(run_dir / "metrics.csv", METRICS_FIELDS), CsvLog(run_dir / "blocks.csv", BLOCK_FIELDS)
    if resume:
        metrics.truncate_after(state.iteration)
        blocks.truncate_after(state.blocks.blocks_done)
    _write_json(run_dir / "run.json", _run_record(trainer, setup, budget))

    def checkpoint() -> None:
        save_checkpoint(ckpt_path, algo=trainer.algo, identity=trainer.identity(),
                        trainer=trainer.state_dict(), env=trainer.env, loop=state.state_dict())

    start, base_elapsed, last_ckpt = clock(), state.elapsed_s, clock()
    stopped = _exhausted(state, budget)
    while stopped is None:
        result = trainer.iterate()
        state.iteration += 1
        state.episodes += len(result.episodes["return"])
        state.uav_steps += result.uav_steps
        state.elapsed_s = base_elapsed + clock() - start
        row = _metrics_row(state, result)
        metrics.append(row)
        for block_row in state.blocks.add(result.episodes):
            blocks.append(block_row)
        _track_milestone(state, result.episodes)
        if on_progress is not None:
            on_progress(row)
        stopped = ("stopping rule" if result.stop and budget.use_stopping_rule else None) or _exhausted(state, budget)
        if stopped is None and clock() - last_ckpt >= setup.checkpoint_every_s:
            checkpoint()
            last_ckpt = clock()
    checkpoint()
    return _finish(trainer, setup, state, stopped, clock)


def _exhausted(state: _LoopState, budget: Budget) -> str | None:
    if budget.max_iterations is not None and state.iteration >= budget.max_iterations:
        return "iteration budget"
    if budget.max_episodes is not None and state.episodes >= budget.max_episodes:
        return "episode budget"
    if budget.max_uav_steps is not None and state.uav_steps >= budget.max_uav_steps:
        return "uav-step budget"
    if budget.max_seconds is not None and state.elapsed_s >= budget.max_seconds:
        return "time budget"
    if budget.stop_at_success is not None and state.milestone is not None and \
            state.milestone["success_rate"] >= budget.stop_at_success:
        return "success reached"
    return None


def _track_milestone(state: _LoopState, episodes: dict[str, np.ndarray]) -> None:
    """Remember the first time the last 1000 training episodes all found everything with
    a success rate >= 0.99 and no collision (with the training-time, sampled actions)."""
    for success, collisions in zip(episodes["success"], episodes["collisions"], strict=True):
        state.recent.append((float(success), float(collisions)))
    if state.milestone is None and len(state.recent) == MILESTONE_EPISODES:
        arr = np.asarray(state.recent)
        rate = float(arr[:, 0].mean())
        if rate >= 0.99 and arr[:, 1].sum() == 0:
            state.milestone = {"success_rate": rate, "iteration": state.iteration, "episodes": state.episodes,
                               "uav_steps": state.uav_steps, "elapsed_s": round(state.elapsed_s, 2)}


def _metrics_row(state: _LoopState, result: Any) -> dict:
    summary = summarize(result.episodes)
    row = {"iteration": state.iteration, "episodes": state.episodes, "uav_steps": state.uav_steps,
           "wall_s": round(state.elapsed_s, 3),
           "uav_steps_per_s": state.uav_steps / state.elapsed_s if state.elapsed_s > 0 else float("nan"),
           **{k: summary[k] for k in ("mean_return", "targets_found", "success_rate", "collisions_per_episode")}}
    row.update({k: v for k, v in result.losses.items() if k in METRICS_FIELDS})
    return row


def _run_record(trainer: Any, setup: RunSetup, budget: Budget) -> dict:
    return {"algo": trainer.algo, "scenario": {"name": setup.scenario.name, "sha256": setup.scenario.sha256,
                                               "source": setup.scenario.source},
            "seed": setup.seed, "command": setup.command, "device": setup.device,
            "config": trainer.config.to_dict(), "budget": asdict(budget),
            "ablate_avoidance": bool(trainer.config.ablate_avoidance),
            **({"ray": setup.ray_figures()} if setup.ray_figures is not None else {})}


def _finish(trainer: Any, setup: RunSetup, state: _LoopState, stopped: str, clock: Clock) -> dict:
    run_dir = Path(setup.run_dir)
    exported = trainer.export()
    env = trainer.env
    training = {"algo": trainer.algo, "command": setup.command, "seed": setup.seed,
                "config": trainer.config.to_dict(), "device": setup.device, "iterations": state.iteration,
                "episodes": state.episodes, "uav_steps": state.uav_steps, "wall_s": round(state.elapsed_s, 2),
                "uav_steps_per_s": round(state.uav_steps / max(state.elapsed_s, 1e-9)),
                "stopped_because": stopped, "reached_0.99_in_training": state.milestone,
                "torch": torch.__version__, "python": platform.python_version(),
                **({"ray": setup.ray_figures()} if setup.ray_figures is not None else {})}
    common = {"spec": exported.spec, "weights": exported.weights, "obs_mean": exported.obs_mean,
              "obs_std": exported.obs_std, "obs_clip": exported.obs_clip,
              "layout_version": env.layout.version, "obs_names": _obs_names(env),
              "action_set": env.action_set, "scenario_name": setup.scenario.name,
              "scenario_sha256": setup.scenario.sha256, "training": training,
              "advisor": getattr(trainer.config, "advisor", None),
              "peer_pool": bool(getattr(trainer.config, "peer_pool", False))}
    path = run_dir / "policy.npz"
    save_artifact(path, **common)
    evaluation: dict = {}
    sampled: dict = {}
    recommended = "greedy"
    if setup.eval_episodes > 0:
        ablate = bool(trainer.config.ablate_avoidance)
        t0 = clock()
        evaluation = evaluate_policy_file(path, setup.scenario, setup.eval_episodes, setup.eval_seed,
                                          ablate_avoidance=ablate)
        evaluation["wall_s"] = round(clock() - t0, 2)
        t0 = clock()
        sampled = evaluate_policy_file(path, setup.scenario, setup.eval_episodes, setup.eval_seed, greedy=False,
                                       ablate_avoidance=ablate)
        sampled["wall_s"] = round(clock() - t0, 2)
        recommended = recommended_mode(evaluation, sampled)
        save_artifact(path, **common, evaluation={**evaluation, "sampled": sampled}, recommended_mode=recommended)
    summary = {"stopped_because": stopped, "training": training, "evaluation": evaluation,
               "evaluation_sampled": sampled, "recommended_mode": recommended, "policy": str(path)}
    _write_json(run_dir / "summary.json", summary)
    return summary


#: How many standard errors a difference between the greedy and the sampled evaluation must
#: exceed before it decides the recommended mode (about a 95 % two-sided bar).
MODE_MARGIN_SE = 2.0


def recommended_mode(greedy: dict, sampled: dict) -> str:
    """The deployment mode the evaluations support: ``sampled`` only where it is better by more
    than the evaluations' noise, else ``greedy`` (deterministic flights repeat, and a small
    evaluation's lucky draw must not decide: a GRU policy's 200 training episodes once
    recommended sampled, which 1000 showed 3 points worse).

    In order: the success rate (the difference against ``MODE_MARGIN_SE`` times its standard
    error, ``sqrt(p_g (1 - p_g) / n_g + p_s (1 - p_s) / n_s)``, with p at least 1 / (2 n) so a
    0 % or 100 % rate still has some noise), then the collisions (counts over the episodes,
    Poisson: the difference against ``MODE_MARGIN_SE * sqrt(c_g + c_s)``, at least 1 collision);
    mean steps do not decide. ``greedy`` and ``sampled`` are evaluation summaries with
    ``episodes``, ``success_rate`` and ``collisions_per_episode``."""
    def success_se(figures: dict) -> float:
        n = max(int(figures["episodes"]), 1)
        p = min(max(float(figures["success_rate"]), 0.5 / n), 1.0 - 0.5 / n)
        return p * (1.0 - p) / n

    lead = float(sampled["success_rate"]) - float(greedy["success_rate"])
    bar = MODE_MARGIN_SE * math.sqrt(success_se(greedy) + success_se(sampled))
    if abs(lead) > bar:
        return "sampled" if lead > 0 else "greedy"
    counts = [float(f["collisions_per_episode"]) * max(int(f["episodes"]), 1) for f in (greedy, sampled)]
    fewer = counts[0] - counts[1]
    if fewer > MODE_MARGIN_SE * math.sqrt(max(counts[0] + counts[1], 1.0)):
        return "sampled"
    return "greedy"


def _obs_names(env: Any) -> list[str]:
    layout = env.layout
    return [f"{name}[{i}]" for name, size in zip(layout.names, layout.sizes, strict=True) for i in range(size)]


def _write_json(path: Path, data: dict) -> None:
    text = json.dumps(data, indent=2, default=_json_default) + "\n"
    atomic_write(path, lambda handle: handle.write(text.encode()))


def _json_default(value: Any) -> Any:
    if isinstance(value, (np.integer, np.floating)):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")
