"""Evaluate a controller on seeded episodes of a scenario: per-episode metrics and a summary.

Paired episodes. ``evaluate(scenario, factory, episodes, seed, n_envs)`` runs the episodes in
batches of ``n_envs`` worlds. Batch ``b`` resets the env with its own seed
(:func:`batch_seed` of ``seed`` and ``b``) and runs without auto-reset until every world has
ended once; later steps of ended worlds are ignored, and the last batch's surplus worlds are
run but not counted. Layouts are drawn at the batch reset and the env's Generator is then
consumed the same way whatever the actions (motion and sensing noise have fixed shapes), so
episode ``j`` (batch ``j // n_envs``, world ``j % n_envs``) is the same world, moving
obstacles included, for every controller given the same ``seed`` and ``n_envs``: comparisons
between policies are paired, and a shorter run is a prefix of a longer one. A controller's own
random draws (sampled actions, the random baseline) restart at each batch from its seed and the
batch's index (its count of resets), so a batch comes out the same whichever batches ran before
it: ``swarmsearch eval --ray`` shards the batches over workers (:mod:`policy.ray_eval`) with
results identical to this function's.

Summary keys (:func:`summarize`): ``episodes``; ``success_rate`` (all targets found by T) and
``success_ci95`` = (low, high), the 95% Wilson score interval; ``mean_steps_to_find_all`` and
``p95_steps_to_find_all``, over successful episodes only (the step at which the last target was
found; the 95th percentile is ``numpy.percentile(..., 95)`` with linear interpolation between
order statistics; None when no episode succeeded); ``collisions_per_episode``,
``border_crossings_per_episode``, ``reflexes_per_episode``; ``coverage`` (mean fraction of visit
cells entered); ``mean_path_length`` (world units flown by the whole team); ``mean_return``
(undiscounted, mean over UAVs); ``mean_targets_found``; ``mean_episode_steps``.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from policy.baselines.base import Controller
from sim.env import SearchEnv
from sim.metrics import METRIC_KEYS
from sim.scenario import Scenario

Z_95 = 1.959963984540054
#: Per-episode columns: where the episode ran, then the env's metrics.
EPISODE_COLUMNS = ("episode", "batch", "slot") + tuple(k for k in METRIC_KEYS if k != "env_index")
ProgressFn = Callable[[int, int], None]


@dataclass(frozen=True)
class EvalResult:
    """One controller on one scenario. ``per_episode`` maps each of :data:`EPISODE_COLUMNS` to an
    (episodes,) array in episode order; ``summary`` is :func:`summarize` of it."""

    scenario: str
    policy: str
    seed: int
    n_envs: int
    per_episode: dict[str, np.ndarray]
    summary: dict[str, Any] = field(default_factory=dict)


def wilson_interval(successes: int, n: int, z: float = Z_95) -> tuple[float, float]:
    """Wilson score interval (low, high) for ``successes`` out of ``n`` (z = 1.96 gives 95%)."""
    if n <= 0:
        return (0.0, 1.0)
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    low = 0.0 if successes == 0 else max(0.0, centre - half)
    high = 1.0 if successes == n else min(1.0, centre + half)
    return (low, high)


def batch_seed(seed: int, batch: int) -> int:
    """The env seed of batch ``batch`` of an evaluation seeded with ``seed``."""
    return int(np.random.SeedSequence([int(seed), int(batch)]).generate_state(1, np.uint64)[0])


def _none_if_nan(value: float) -> float | None:
    return None if value is None or not math.isfinite(value) else float(value)


def summarize(per_episode: dict[str, np.ndarray]) -> dict[str, Any]:
    """The summary of the module docstring from per-episode arrays."""
    success = np.asarray(per_episode["success"], bool)
    n = int(success.size)
    steps = np.asarray(per_episode["steps_to_find_all"], float)[success]
    mean = lambda key: float(np.mean(per_episode[key])) if n else float("nan")  # noqa: E731
    return {
        "episodes": n,
        "success_rate": float(success.mean()) if n else float("nan"),
        "success_ci95": list(wilson_interval(int(success.sum()), n)),
        "mean_steps_to_find_all": _none_if_nan(float(steps.mean())) if steps.size else None,
        "p95_steps_to_find_all": _none_if_nan(float(np.percentile(steps, 95))) if steps.size else None,
        "collisions_per_episode": mean("collisions"),
        "border_crossings_per_episode": mean("border_crossings"),
        "reflexes_per_episode": mean("reflexes"),
        "coverage": mean("coverage"),
        "mean_path_length": mean("path_length"),
        "mean_return": mean("return"),
        "mean_targets_found": mean("targets_found"),
        "mean_episode_steps": mean("steps"),
    }


def _run_batch(env: SearchEnv, controller: Controller, wanted: int) -> dict[int, dict[str, Any]]:
    """Step one reset batch until worlds 0..wanted-1 have all ended; their first episodes."""
    obs = env.observe()
    controller.reset(env)
    first: dict[int, dict[str, Any]] = {}
    for _ in range(env.scenario.episode.max_steps + 1):
        obs, _, _, _, info = env.step(controller.act(env, obs))
        episode = info.get("episode")
        if episode is not None:
            for i, slot in enumerate(np.asarray(episode["env_index"]).tolist()):
                if slot < wanted and slot not in first:
                    first[slot] = {k: v[i] for k, v in episode.items()}
        if len(first) >= wanted:
            return first
    raise RuntimeError(f"evaluation batch did not end within max_steps={env.scenario.episode.max_steps}")


def evaluate(scenario: Scenario, controller_factory: Callable[[], Controller], episodes: int, seed: int,
             n_envs: int = 64, policy_name: str = "", progress: ProgressFn | None = None) -> EvalResult:
    """Run exactly ``episodes`` paired, seeded episodes (module docstring) with a fresh controller.

    ``controller_factory()`` builds the controller once; it is ``reset`` at each batch.
    ``progress(done, total)`` is called after each batch.
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    if n_envs < 1:
        raise ValueError(f"n_envs must be >= 1, got {n_envs}")
    width = min(int(n_envs), int(episodes))
    env = batch_env(scenario, seed, width)
    controller = controller_factory()
    rows: list[dict[str, Any]] = []
    for batch in range(batch_count(episodes, width)):
        rows += evaluate_batch(env, controller, seed, batch, episodes)
        if progress is not None:
            progress(len(rows), episodes)
    return eval_result(scenario, policy_name, seed, width, rows)


# The pieces of evaluate(), which a sharded evaluation (policy.ray_eval) runs batch by batch.
def batch_count(episodes: int, width: int) -> int:
    """How many batches of ``width`` worlds ``episodes`` episodes take."""
    return math.ceil(episodes / width)


def batch_env(scenario: Scenario, seed: int, width: int) -> SearchEnv:
    """The env every batch of an evaluation resets: ``width`` worlds, no auto-reset."""
    return SearchEnv(scenario, n_envs=width, seed=batch_seed(seed, 0), autoreset=False)


def evaluate_batch(env: SearchEnv, controller: Controller, seed: int, batch: int,
                   episodes: int) -> list[dict[str, Any]]:
    """Batch ``batch`` of an evaluation of ``episodes`` episodes: reset ``env`` to its seed, run it
    with ``controller`` (reset first); one row per counted episode (``episode``, ``batch``,
    ``slot`` and the env's metrics)."""
    width = env.n_envs
    env.reset(seed=batch_seed(seed, batch))
    wanted = min(width, episodes - batch * width)
    first = _run_batch(env, controller, wanted)
    return [{"episode": batch * width + slot, "batch": batch, "slot": slot, **first[slot]} for slot in range(wanted)]


def skip_batch(env: SearchEnv, controller: Controller, seed: int, batch: int) -> None:
    """The resets batch ``batch`` makes, without its steps: a controller's draws depend only on
    its seed and how many resets came before (the trained-policy controllers re-seed at each
    reset from that count, the random baseline too), so a fresh controller reset once per earlier
    batch acts in a later batch as it would in a run of every batch."""
    env.reset(seed=batch_seed(seed, batch))
    controller.reset(env)


def eval_result(scenario: Scenario, policy_name: str, seed: int, width: int,
                rows: Sequence[dict[str, Any]]) -> EvalResult:
    """The :class:`EvalResult` of the rows of every batch, in batch order."""
    per_episode = {key: np.asarray([row[key] for row in rows]) for key in EPISODE_COLUMNS}
    return EvalResult(scenario=scenario.name, policy=policy_name, seed=int(seed), n_envs=width,
                      per_episode=per_episode, summary=summarize(per_episode))


def write_episodes_csv(path: str | Path, results: Sequence[EvalResult]) -> Path:
    """One CSV row per episode per result: ``scenario, policy, seed`` then :data:`EPISODE_COLUMNS`."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(("scenario", "policy", "seed") + EPISODE_COLUMNS)
        for result in results:
            columns = [result.per_episode[key] for key in EPISODE_COLUMNS]
            for values in zip(*columns, strict=True):
                writer.writerow([result.scenario, result.policy, result.seed, *(_csv_value(v) for v in values)])
    return path


def _csv_value(value: Any) -> Any:
    if isinstance(value, (bool, np.bool_)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return "" if not math.isfinite(value) else repr(float(value))
    return int(value) if isinstance(value, np.integer) else value
