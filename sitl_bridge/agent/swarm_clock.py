"""The swarm clock: the time base that radar, team messages and tracks are stamped in.

With a real radar and ``speed = 1`` it is Unix time. A simulator running ``speed`` times
faster than real time stamps its radar with its own simulated clock; the agent then follows
that clock: it advances ``speed`` simulated seconds per wall second from the last anchor and
re-anchors on a radar stamp that disagrees by more than ``resync_s``. Processes that share
``epoch_unix_s`` (the simulator's start, given by the swarm launcher) agree from the start:
their clock reads ``epoch + (unix_now - epoch) * speed``.
"""

from __future__ import annotations

import time
from collections.abc import Callable


def decision_phase_s(uav: int, step_s: float, n_uav: int) -> float:
    """Where in each decision step UAV ``uav`` of a team of ``n_uav`` decides: swarm seconds
    ``uav / n_uav * step_s`` after a multiple of ``step_s`` on the swarm clock (every agent knows
    its scenario's team size).

    Agents that decide at the same instant wake together and queue for the machine's cores:
    a swarm whose agents took off together decided within a few tens of milliseconds of each
    other every step (measured: 10 of 16 agents inside 65 ms of a 500 ms step), and the last
    one of the bunch waited for the others' decisions before its own ran (issue 15). Spread
    evenly, the gaps are all 1 / N of the step. The golden-ratio spacing used before (no team
    size needed, gaps 0.45 / N to 1.9 / N) left at 16 UAVs one agent deciding 17 ms after
    another: it waited 2-3 ms at the median while the other agents decoded that one's team
    message, the rest 0.2-0.5 ms (``bench swarm``, 2026-12-18).
    """
    if n_uav < 1 or not 0 <= uav < n_uav:
        raise ValueError(f"uav {uav} is not one of a team of {n_uav}")
    return uav / n_uav * step_s


class SwarmClock:
    """Seconds on the swarm's clock, advancing ``speed`` times faster than the monotonic clock."""

    def __init__(self, speed: float = 1.0, epoch_unix_s: float | None = None, resync_s: float = 0.25,
                 unix: Callable[[], float] = time.time, monotonic: Callable[[], float] = time.monotonic) -> None:
        if not speed > 0:
            raise ValueError(f"speed must be > 0, got {speed}")
        self.speed = speed
        self.resync_s = resync_s
        self._monotonic = monotonic
        now_unix = unix()
        epoch = now_unix if epoch_unix_s is None else epoch_unix_s
        self._anchor_stamp_s = epoch + (now_unix - epoch) * speed
        self._anchor_mono_s = monotonic()
        self.resyncs = 0

    def now(self) -> float:
        """Current swarm time, seconds."""
        return self._anchor_stamp_s + (self._monotonic() - self._anchor_mono_s) * self.speed

    def observe(self, stamp_s: float, heard_s: float | None = None) -> None:
        """A message stamped ``stamp_s`` arrived at ``heard_s`` (our clock then; default now):
        follow its clock if ours was off by more than ``resync_s`` at that moment. Comparing
        with the time it was heard, not the time it is read, keeps a message that waited in a
        queue from pulling the clock back."""
        reference = self.now() if heard_s is None else heard_s
        error = stamp_s - reference
        if abs(error) > self.resync_s:
            self._anchor_stamp_s += error
            self.resyncs += 1

    def monotonic_s(self) -> float:
        """The wall-clock source this clock advances from (monotonic seconds): what the agent's
        decision loop paces itself by, so a test can drive the loop and the clock together."""
        return self._monotonic()

    def wall_until_phase(self, phase_s: float, period_s: float) -> float:
        """Wall seconds from now until the swarm clock next reads ``k * period_s + phase_s``
        (swarm seconds, any integer k): 0 up to, not including, one period."""
        return self.wall_seconds((phase_s - self.now()) % period_s)

    def wall_seconds(self, swarm_seconds: float) -> float:
        """Wall-clock duration of ``swarm_seconds`` of swarm time."""
        return swarm_seconds / self.speed
