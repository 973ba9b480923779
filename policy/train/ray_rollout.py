"""PPO whose rollouts Ray actors collect: ``swarmsearch train --ray``.

The learner (the calling process) holds the networks, the optimiser and the running statistics;
W rollout workers (Ray actors of one CPU each, on any node of the cluster) each step their share
of the run's ``n_envs`` worlds (:func:`split_envs`). Every iteration, synchronously:

1. the learner puts one snapshot in the object store: the policy's and critic's weights (on the
   CPU) and the observation and return statistics;
2. every worker loads it and runs :meth:`PPOTrainer.collect_rollout`, the rollout the
   single-process trainer runs (torch on the CPU, one thread per worker), so whatever makes that
   rollout faster makes the workers faster;
3. the learner joins the buffers along the env axis in worker order, folds the statistics each
   worker gathered during its rollout into its own (Chan's parallel update, worker order:
   :meth:`RunningMeanStd.merge`) and runs one PPO update (:meth:`PPOTrainer.update_from`) on its
   device (``--device``: the GPU when there is one). The memoryless and the recurrent
   (``memory="gru"``) policies share this rollout and this update.

Seeds: worker ``w``'s worlds and action sampling come from :func:`worker_seed` of the run's seed
and ``w``; nothing depends on the order in which workers finish, so a run with a fixed seed and
worker count repeats bit for bit. (It is not the single-process run: the worlds are split and
seeded otherwise; it learns the same per UAV-step.)

Faults: Ray restarts a worker that dies (``max_restarts``, :data:`WORKER_MAX_RESTARTS`) and runs
the calls it was sent again on the new process (``max_task_retries``). Each rollout returns,
besides its buffer, the worker's state after it (worlds, generators, recurrent state; a pickle)
as a second object that stays in the object store, owned by the learner, so it outlives the
worker. A fresh process knows it is not the state the learner expects (its *token*, the number
of rollouts its state has seen, differs) and says so instead of collecting; the learner restores
it from its last state and asks again: the same rollout, so a run in which a worker was killed
is the run without the kill. Losing the node that holds a state object
cannot be repaired so; the error says so and ``--resume`` continues from the last checkpoint.

Checkpoints hold the learner's state and every worker's, so ``--resume`` continues the very same
episodes; the worker count is part of the run's identity (a resume with another count is refused).

Time for the timing figures (:meth:`RayPPOTrainer.figures`) comes from an injected clock; this
module never reads the wall clock itself.
"""

from __future__ import annotations

import logging
import os
import pickle
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import torch

from policy.runtime.normalization import RunningMeanStd
from policy.train.base import ExportedPolicy, IterationResult
from policy.train.episode_stats import concat_episodes
from policy.train.ppo import PPOConfig, PPOTrainer
from sim.env import SearchEnv
from sim.scenario import Scenario

__all__ = ["WORKER_MAX_RESTARTS", "RayPPOTrainer", "RolloutWorker", "cluster_cpus", "split_envs", "worker_seed"]

log = logging.getLogger(__name__)
Clock = Callable[[], float]

#: how often Ray restarts one rollout worker that died, over a run
WORKER_MAX_RESTARTS = 4
#: how many times one iteration restores one worker and collects its rollout again before giving up
MAX_RECOLLECTIONS = 3


def cluster_cpus() -> int:
    """The CPUs of the Ray cluster this process is connected to (every node's, idle or not)."""
    import ray

    return int(ray.cluster_resources().get("CPU", 0))


def split_envs(n_envs: int, workers: int) -> list[int]:
    """The worlds each of ``workers`` workers steps: ``n_envs`` split as evenly as can be, the
    first workers taking one more when it does not divide. ValueError when a worker would get none."""
    if workers < 1:
        raise ValueError(f"--ray-workers must be >= 1, got {workers}")
    if n_envs < workers:
        raise ValueError(f"--n-envs {n_envs} is fewer than --ray-workers {workers}: each worker steps at "
                         "least one world (raise --n-envs, or use fewer workers)")
    base, extra = divmod(n_envs, workers)
    return [base + (1 if w < extra else 0) for w in range(workers)]


def worker_seed(seed: int, worker: int) -> int:
    """The seed of worker ``worker``'s trainer (its worlds and its action sampling) in a run seeded
    ``seed``: a 31-bit draw of ``SeedSequence([seed, worker, 0x5241])`` (0x5241: "RA", apart from
    the seeds the trainer derives itself)."""
    return int(np.random.SeedSequence([int(seed), int(worker), 0x5241]).generate_state(1, np.uint32)[0] >> 1)


class _RecordingMeanStd(RunningMeanStd):
    """Running statistics that also keep, in ``fresh``, those of only the batches folded in since
    they were made (what a worker reports back to the learner)."""

    def __init__(self, state: dict) -> None:
        super().__init__(len(state["mean"]))
        self.load_state_dict(state)
        self.fresh = RunningMeanStd(len(state["mean"]))
        self.fresh.count, self.fresh.var = 0.0, np.zeros_like(self.fresh.var)

    def update(self, batch: np.ndarray) -> None:
        super().update(batch)
        self.fresh.update(batch)

    def moments(self) -> tuple[np.ndarray, np.ndarray, float]:
        return self.fresh.mean, self.fresh.var, self.fresh.count


@dataclass
class WorkerRollout:
    """What one worker hands back: its rollout buffer (T, E_w, U, ...), the episodes it finished,
    the moments (mean, var, count) of the observations and returns its statistics saw, and the
    seconds its rollout took by the injected clock."""

    buffer: dict[str, np.ndarray]
    episodes: list[dict]
    obs_moments: tuple[np.ndarray, np.ndarray, float]
    ret_moments: tuple[np.ndarray, np.ndarray, float]
    rollout_s: float


class RolloutWorker:
    """One Ray actor: a :class:`PPOTrainer` on the CPU over its share of the worlds, used only for
    :meth:`PPOTrainer.collect_rollout` (its own networks are overwritten by every snapshot)."""

    def __init__(self, scenario: Scenario, config: PPOConfig, seed: int, clock: Clock | None = None) -> None:
        torch.set_num_threads(1)
        self.trainer = PPOTrainer(scenario, config, seed=seed, device="cpu")
        self.clock = clock
        self.token = 0

    def pid(self) -> int:
        """The worker's process id (the tests kill it)."""
        return os.getpid()

    def collect(self, snapshot: dict, token: int) -> tuple[WorkerRollout | None, bytes | None]:
        """One rollout with the learner's ``snapshot``, and the worker's state after it; (None,
        None) when this worker's state is not the one the learner expects (``token``)."""
        if token != self.token:
            return None, None
        trainer = self.trainer
        start = self.clock() if self.clock is not None else 0.0
        trainer.policy.load_state_dict(snapshot["policy"])
        trainer.critic.load_state_dict(snapshot["critic"])
        obs_rms, ret_rms = _RecordingMeanStd(snapshot["obs_rms"]), _RecordingMeanStd(snapshot["ret_rms"])
        trainer.obs_rms, trainer.ret_rms = obs_rms, ret_rms
        buffer, episodes = trainer.collect_rollout()
        seen = buffer["obs"].shape[0] * buffer["obs"].shape[1] * buffer["obs"].shape[2]
        if trainer.config.normalize_obs and obs_rms.fresh.count != seen:
            raise RuntimeError(f"the rollout folded {obs_rms.fresh.count:g} observations into obs_rms.update, not "
                               f"{seen}: it updates its statistics another way, which this worker cannot report")
        self.token += 1
        rollout_s = self.clock() - start if self.clock is not None else 0.0
        return (WorkerRollout(buffer, episodes, obs_rms.moments(), ret_rms.moments(), rollout_s),
                self.state())

    def state(self) -> bytes:
        """Everything the next rollout depends on (the trainer's state, its worlds, the token)."""
        return pickle.dumps({"token": self.token, "trainer": self.trainer.state_dict(), "env": self.trainer.env},
                            protocol=pickle.HIGHEST_PROTOCOL)

    def restore(self, state: bytes | None, token: int) -> int:
        """Take a state made by :meth:`state` (None: the state it was built with, token 0); returns the token."""
        if state is not None:
            payload = pickle.loads(state)  # made by state() of this run (see the checkpoint module)
            self.trainer.load_state_dict(payload["trainer"], payload["env"])
            self.token = int(payload["token"])
        elif token != 0 or self.token != 0:
            raise RuntimeError(f"worker asked to restore token {token} without a state")
        return self.token


def _cpu_state(module: torch.nn.Module) -> dict[str, torch.Tensor]:
    return {k: v.detach().cpu() for k, v in module.state_dict().items()}


class RayPPOTrainer:
    """The trainer interface of :mod:`policy.train.base` over Ray rollout workers (module docstring).

    Ray must be connected (``ray.init``; ``swarmsearch train --ray`` does it through
    :mod:`sitl_bridge.commands.ray_options`). ``workers`` actors of one CPU each are started here;
    :meth:`close` ends them.
    """

    algo = "ppo"

    def __init__(self, scenario: Scenario, config: PPOConfig, seed: int, device: torch.device | str,
                 workers: int, clock: Clock | None = None) -> None:
        import ray

        if not ray.is_initialized():
            raise ValueError("the Ray trainer needs a connected Ray (ray.init, or swarmsearch train --ray)")
        self.shares = split_envs(config.n_envs, workers)
        self.scenario = scenario
        self.clock = clock
        # the learner steps no world: one is there for the layout, the action set and the spec
        probe = SearchEnv(scenario, n_envs=1, seed=seed, ablate_avoidance=config.ablate_avoidance)
        self.learner = PPOTrainer(scenario, config, seed=seed, device=device, env=probe)
        # a call to a worker that is restarting waits for it and runs there (max_task_retries=-1); actor
        # handles are typed Any: ray's stubs type the decorated class as a union with the plain one
        actor: Any = ray.remote(num_cpus=1, max_restarts=WORKER_MAX_RESTARTS, max_task_retries=-1)(RolloutWorker)
        self.workers: list[Any] = [
            actor.remote(scenario, replace(config, n_envs=share), worker_seed(seed, w), clock)
            for w, share in enumerate(self.shares)]
        self.tokens = [0] * len(self.workers)
        self.states: list[Any] = [None] * len(self.workers)  # ObjectRefs of each worker's last state
        self.timing = {"iterations": 0, "snapshot_s": 0.0, "collect_s": 0.0, "worker_rollout_s": 0.0,
                       "slowest_rollout_s": 0.0, "join_s": 0.0, "update_s": 0.0, "recollections": 0}
        start = self._tick()
        self.worker_pids()  # every worker built (torch, its worlds, the compiled kernels) before training starts
        self.startup_s = self._tick() - start

    # ------------------------------------------------------------------ the trainer interface
    @property
    def config(self) -> PPOConfig:
        return self.learner.config

    @property
    def env(self) -> SearchEnv:
        return self.learner.env

    @property
    def policy(self) -> torch.nn.Module:
        return self.learner.policy

    def identity(self) -> dict:
        return {**self.learner.identity(), "ray_workers": len(self.workers)}

    def export(self) -> ExportedPolicy:
        return self.learner.export()

    def state_dict(self) -> dict:
        import ray

        blobs = [b"" if ref is None else ray.get(ref) for ref in self.states]
        return {**self.learner.state_dict(), "ray_workers": {"tokens": list(self.tokens), "states": blobs}}

    def load_state_dict(self, state: dict, env: SearchEnv) -> None:
        import ray

        workers = state["ray_workers"]
        self.learner.load_state_dict({k: v for k, v in state.items() if k != "ray_workers"}, env)
        self.tokens = [int(t) for t in workers["tokens"]]
        self.states = [ray.put(blob) if blob else None for blob in workers["states"]]
        ray.get([w.restore.remote(s, t) for w, s, t in zip(self.workers, self.states, self.tokens, strict=True)])

    def iterate(self) -> IterationResult:
        """Every worker's rollout with the current weights, then one PPO update on their union."""
        import ray

        tick = self._tick()
        snapshot = ray.put({"policy": _cpu_state(self.learner.policy), "critic": _cpu_state(self.learner.critic),
                            "obs_rms": self.learner.obs_rms.state_dict(),
                            "ret_rms": self.learner.ret_rms.state_dict()})
        tock = self._tick()
        pending = [w.collect.options(num_returns=2).remote(snapshot, t)
                   for w, t in zip(self.workers, self.tokens, strict=True)]
        rollouts = [self._gather(i, refs, snapshot) for i, refs in enumerate(pending)]
        collected = self._tick()
        buffer = {k: np.concatenate([r.buffer[k] for r in rollouts], axis=1) for k in rollouts[0].buffer}
        for r in rollouts:
            self.learner.obs_rms.merge(*r.obs_moments)
            self.learner.ret_rms.merge(*r.ret_moments)
        episodes = concat_episodes([e for r in rollouts for e in r.episodes])
        joined = self._tick()
        losses = self.learner.update_from(buffer)
        done = self._tick()
        uav_steps = self.config.n_steps * sum(self.shares) * self.env.n_uav
        self.learner.uav_steps += uav_steps
        t = self.timing
        t["iterations"] += 1
        t["snapshot_s"] += tock - tick
        t["collect_s"] += collected - tock
        t["worker_rollout_s"] += sum(r.rollout_s for r in rollouts)
        t["slowest_rollout_s"] += max(r.rollout_s for r in rollouts)
        t["join_s"] += joined - collected
        t["update_s"] += done - joined
        return IterationResult(episodes=episodes, uav_steps=uav_steps, losses=losses)

    # ------------------------------------------------------------------ workers
    def _tick(self) -> float:
        return self.clock() if self.clock is not None else 0.0

    def _gather(self, index: int, refs: list, snapshot: Any) -> WorkerRollout:
        """Worker ``index``'s rollout. A call to a worker that died runs again on the process Ray
        restarts (``max_task_retries``); that fresh process answers "not my state" (None), is
        restored from the worker's last state and asked again (module docstring)."""
        import ray
        from ray.exceptions import ObjectLostError, RayActorError

        worker = self.workers[index]
        for _ in range(MAX_RECOLLECTIONS + 1):
            try:
                rollout = ray.get(refs[0])
                if rollout is not None:
                    self.tokens[index] += 1
                    self.states[index] = refs[1]
                    return rollout
                log.warning("rollout worker %d came back as a new process; restoring its state and collecting "
                            "its rollout again", index)
                self.timing["recollections"] += 1
                ray.get(worker.restore.remote(self.states[index], self.tokens[index]))
            except ObjectLostError as exc:
                raise RuntimeError(f"rollout worker {index}: its last state was lost with its node ({exc}); "
                                   "continue from the last checkpoint with --resume") from exc
            except RayActorError as exc:
                raise RuntimeError(f"rollout worker {index} is gone for good (Ray restarted it "
                                   f"{WORKER_MAX_RESTARTS} times, or its node left): {exc}; continue from the "
                                   "last checkpoint with --resume") from exc
            refs = worker.collect.options(num_returns=2).remote(snapshot, self.tokens[index])
        raise RuntimeError(f"rollout worker {index} could not collect one rollout in {MAX_RECOLLECTIONS + 1} tries; "
                           "continue from the last checkpoint with --resume")

    def worker_pids(self) -> list[int]:
        """The process id of every worker, in worker order."""
        import ray

        return [int(pid) for pid in ray.get([w.pid.remote() for w in self.workers])]

    def figures(self) -> dict:
        """The workers, the worlds each steps, the seconds they took to start (before training's
        clock starts, as a single-process trainer's set-up), and (once iterations ran here: a resumed
        run counts from the resume) ``timing``, seconds by the injected clock: ``collect_s`` is the
        learner's wait for every rollout, ``slowest_rollout_s`` the sum over iterations of the
        slowest worker's own rollout, ``worker_rollout_s`` of all of them, ``update_s`` the PPO
        updates; ``ray_overhead_s`` what Ray adds on the critical path (the wait beyond the slowest
        rollout: transfers, serialisation, scheduling; the snapshot and the join)."""
        out: dict = {"workers": len(self.shares), "envs_per_worker": list(self.shares),
                     "startup_s": round(self.startup_s, 3)}
        t = self.timing
        if t["iterations"]:
            overhead = t["collect_s"] - t["slowest_rollout_s"] + t["snapshot_s"] + t["join_s"]
            out["timing"] = {**{k: round(v, 3) if isinstance(v, float) else v for k, v in t.items()},
                             "ray_overhead_s": round(overhead, 3)}
        return out

    def close(self) -> None:
        """End the workers (their CPUs go back to the cluster)."""
        import ray

        for worker in self.workers:
            ray.kill(worker, no_restart=True)
        self.workers = []
