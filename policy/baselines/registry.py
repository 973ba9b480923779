"""The baseline registry: ``get_baseline(name, scenario, seed)`` and :data:`BASELINE_NAMES`."""

from __future__ import annotations

from collections.abc import Callable

from policy.baselines.base import Controller
from policy.baselines.bayes_search import BayesSearch
from policy.baselines.drift_sweep import DriftSweep
from policy.baselines.greedy_frontier import GreedyFrontier
from policy.baselines.herding_sweep import HerdingSweep
from policy.baselines.lawnmower import Lawnmower
from policy.baselines.noisy_lawnmower import NoisyLawnmower
from policy.baselines.pooled_sweep import PooledSweep
from policy.baselines.random_baseline import RandomController
from sim.scenario import Scenario

_FACTORIES: dict[str, Callable[[Scenario, int], Controller]] = {
    "random": lambda scenario, seed: RandomController(seed),
    "lawnmower": lambda scenario, seed: Lawnmower(),
    "greedy-frontier": lambda scenario, seed: GreedyFrontier(),
    "bayes-search": lambda scenario, seed: BayesSearch(),
    "noisy-lawnmower": lambda scenario, seed: NoisyLawnmower(seed),
    "herding-sweep": lambda scenario, seed: HerdingSweep(),
    "drift-sweep": lambda scenario, seed: DriftSweep(),
    "pooled-sweep": lambda scenario, seed: PooledSweep(),
}

#: Names accepted by :func:`get_baseline`, in the order tables list them.
BASELINE_NAMES: tuple[str, ...] = tuple(_FACTORIES)


def get_baseline(name: str, scenario: Scenario, seed: int = 0) -> Controller:
    """A fresh baseline controller. ``seed`` feeds the Generator of ``random`` and
    ``noisy-lawnmower`` (the others are deterministic). Raises ValueError naming the known
    baselines for an unknown name."""
    try:
        factory = _FACTORIES[name]
    except KeyError:
        raise ValueError(f"unknown baseline '{name}': choose one of {list(BASELINE_NAMES)}") from None
    return factory(scenario, int(seed))
