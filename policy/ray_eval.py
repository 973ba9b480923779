"""Seeded evaluation sharded over Ray actors: ``swarmsearch eval --ray``.

The episodes of :func:`policy.evaluate.evaluate` come in batches of ``n_envs`` worlds, each reset
to its own seed (:func:`policy.evaluate.batch_seed`). Here W workers (Ray actors of one CPU
each) run whole batches: batches are handed out in order, one at a time, to whichever worker is
free, and the rows are joined in batch order, so the per-episode arrays and the summary are
those of the local evaluation, bit for bit, whatever the worker count or timing.

A worker builds its controller once from the factory it was given (a baseline, or a trained
policy already loaded and checked by the caller: workers read no files) and, before a batch,
makes the resets of the batches it did not run (:func:`policy.evaluate.skip_batch`): a
controller's draws depend only on its seed and its count of resets. A worker that dies is
restarted by Ray and its batch run again there (a fresh controller, fast-forwarded the same way).

Torch-free, like the rest of the evaluation path.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

from policy.baselines.base import Controller
from policy.evaluate import (
    EvalResult,
    ProgressFn,
    batch_count,
    batch_env,
    eval_result,
    evaluate_batch,
    skip_batch,
)
from sim.scenario import Scenario

__all__ = ["EvalWorker", "evaluate_on_ray"]

log = logging.getLogger(__name__)

#: how often Ray restarts one evaluation worker that died
WORKER_MAX_RESTARTS = 4
#: how many times Ray runs one batch again on a restarted worker
MAX_RERUNS = 3


class EvalWorker:
    """One Ray actor: an evaluation env and one controller, running the batches it is handed."""

    def __init__(self, scenario: Scenario, factory: Callable[[], Controller], seed: int, width: int) -> None:
        self.env = batch_env(scenario, seed, width)
        self.factory = factory
        self.seed = seed
        self.controller = factory()
        self.position = 0  # the batch the controller's reset count stands at

    def run(self, batch: int, episodes: int) -> list[dict[str, Any]]:
        """The rows of batch ``batch`` (:func:`policy.evaluate.evaluate_batch`)."""
        if batch < self.position:  # handed an earlier batch: start the controller over
            self.controller, self.position = self.factory(), 0
        while self.position < batch:
            skip_batch(self.env, self.controller, self.seed, self.position)
            self.position += 1
        rows = evaluate_batch(self.env, self.controller, self.seed, batch, episodes)
        self.position = batch + 1
        return rows


def evaluate_on_ray(scenario: Scenario, controller_factory: Callable[[], Controller], episodes: int, seed: int,
                    workers: int, n_envs: int = 64, policy_name: str = "",
                    progress: ProgressFn | None = None) -> EvalResult:
    """:func:`policy.evaluate.evaluate` with the batches run by ``workers`` Ray actors (module
    docstring); the same result. Ray must be connected. ``progress(done, total)`` after each batch
    (in the order they finish)."""
    import ray
    from ray.exceptions import RayActorError

    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    if n_envs < 1:
        raise ValueError(f"n_envs must be >= 1, got {n_envs}")
    if workers < 1:
        raise ValueError(f"--ray-workers must be >= 1, got {workers}")
    width = min(int(n_envs), int(episodes))
    n_batches = batch_count(episodes, width)
    # a batch whose worker died runs again on the process Ray restarts (max_task_retries); actor
    # handles are typed Any: ray's stubs type the decorated class as a union with the plain one
    actor: Any = ray.remote(num_cpus=1, max_restarts=WORKER_MAX_RESTARTS, max_task_retries=MAX_RERUNS)(EvalWorker)
    factory_ref = ray.put(controller_factory)
    pool: list[Any] = [actor.remote(scenario, factory_ref, seed, width) for _ in range(min(workers, n_batches))]
    results: dict[int, list[dict[str, Any]]] = {}
    in_flight: dict[Any, tuple[int, int]] = {}  # ref -> (worker, batch)
    queue = list(range(n_batches))  # handed out in order: each worker meets its batches in order

    def hand_out(index: int) -> None:
        batch = queue.pop(0)
        in_flight[pool[index].run.remote(batch, episodes)] = (index, batch)

    try:
        for index in range(len(pool)):
            hand_out(index)
        while in_flight:
            done, _ = ray.wait(list(in_flight), num_returns=1)
            index, batch = in_flight.pop(done[0])
            try:
                results[batch] = ray.get(done[0])
            except RayActorError as exc:
                raise RuntimeError(f"evaluation worker {index} is gone for good (Ray restarted it "
                                   f"{WORKER_MAX_RESTARTS} times, or its node left): {exc}") from exc
            if progress is not None:
                progress(sum(len(rows) for rows in results.values()), episodes)
            if queue:
                hand_out(index)
    finally:
        for worker in pool:
            ray.kill(worker, no_restart=True)
    rows = [row for batch in range(n_batches) for row in results[batch]]
    return eval_result(scenario, policy_name, seed, width, rows)
