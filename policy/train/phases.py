"""Where a trainer's time goes: seconds per phase (the env's step, acting, the update),
measured only when a clock is injected.

Trainers wrap their phases in ``with self.phases.phase("env"): ...``. The default
:class:`PhaseTimes` has no clock and records nothing, so training itself never reads a clock
(:mod:`policy.train.loop`'s rule); ``swarmsearch bench train`` injects ``time.perf_counter``
through :func:`policy.train.api.train` and reports the split. Phases may nest (the PPO
rollout's ``"rollout"`` holds its ``"env"`` steps); each name sums its own intervals.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager

__all__ = ["PHASES", "PhaseTimes"]

#: the phases the trainers record: ``rollout`` (collecting experience, the env's step
#: included), ``env`` (the env's step alone) and ``update`` (the learning step)
PHASES = ("rollout", "env", "update")


class PhaseTimes:
    """Seconds per phase name, summed over every interval timed with ``clock`` (monotonic
    seconds); without a clock, :meth:`phase` times nothing and :attr:`seconds` stays empty."""

    def __init__(self, clock: Callable[[], float] | None = None) -> None:
        self.clock = clock
        self.seconds: dict[str, float] = {}

    @contextmanager
    def phase(self, name: str) -> Iterator[None]:
        """Time the ``with`` block under ``name`` (nothing without a clock)."""
        if self.clock is None:
            yield
            return
        start = self.clock()
        try:
            yield
        finally:
            self.seconds[name] = self.seconds.get(name, 0.0) + self.clock() - start

    def split(self) -> dict[str, float]:
        """``env_s``, ``act_s`` (the rollout less the env's step) and ``update_s``, seconds."""
        env = self.seconds.get("env", 0.0)
        return {"env_s": env, "act_s": max(0.0, self.seconds.get("rollout", 0.0) - env),
                "update_s": self.seconds.get("update", 0.0)}
