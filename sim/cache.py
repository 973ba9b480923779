"""Per-scenario constants, computed once per scenario object.

Scenarios are frozen, so numbers derived from one (arrays of sizes, lookup tables) never
change; the step functions look them up by the scenario's identity instead of rebuilding them
every step. Hashing a scenario walks all its fields, so the cache keys on ``id`` and keeps the
scenario alive while cached (so the id cannot be reused); it holds at most
:data:`MAX_SCENARIOS` scenarios per function, dropping the oldest.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import TypeVar

from sim.scenario import Scenario

T = TypeVar("T")
MAX_SCENARIOS = 64


def per_scenario(build: Callable[[Scenario], T]) -> Callable[[Scenario], T]:
    """Decorator: ``build(scenario)`` evaluated once per scenario object."""
    cache: dict[int, tuple[Scenario, T]] = {}

    @functools.wraps(build)
    def cached(scenario: Scenario) -> T:
        hit = cache.get(id(scenario))
        if hit is not None and hit[0] is scenario:
            return hit[1]
        value = build(scenario)
        if len(cache) >= MAX_SCENARIOS:
            del cache[next(iter(cache))]
        cache[id(scenario)] = (scenario, value)
        return value

    return cached
