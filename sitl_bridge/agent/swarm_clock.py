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

    def wall_seconds(self, swarm_seconds: float) -> float:
        """Wall-clock duration of ``swarm_seconds`` of swarm time."""
        return swarm_seconds / self.speed
