"""The server's planned UAV failures: the scenario's ``[attrition]`` plan on the server's clock.

The plan is the simulator's own: :func:`sim.attrition.draw_failure_steps`, drawn by
:func:`sim.layout.reset_worlds` when :class:`~sitl_bridge.sitl.world_truth.ScenarioWorld` lays out
its world from the server's world Generator (``swarmsearch sitl --seed``), so the same seed gives
the same UAVs failing at the same steps. Step k of the plan is simulated second
``k * space.step_s`` of the server, the clock the world truth advances its scenario steps on
(:meth:`ScenarioWorld.advance`: one step per ``step_s`` from the server's start); the vehicle
fails at the first server tick at or after that second, as the env fails a UAV at the start of
step k (:func:`sim.attrition.fail_due_uavs`).

Vehicle i is the scenario's UAV i: plan entries for UAVs the server does not fly (``--vehicles``
fewer than the scenario's) are left out, with a warning.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import numpy as np

from sim.attrition import NO_FAILURE
from sim.scenario import Scenario

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class PlannedFailure:
    """UAV ``uav`` (0-based vehicle index) fails at scenario step ``step``, server second ``time_s``."""

    uav: int
    step: int
    time_s: float

    def __post_init__(self) -> None:
        if self.uav < 0 or self.step < 0 or not self.time_s >= 0:
            raise ValueError(f"a planned failure needs uav >= 0, step >= 0 and time_s >= 0, got {self}")


@dataclass(frozen=True)
class FailureRecord:
    """What the server did: vehicle ``uav`` failed at server second ``time_s`` (the tick it
    happened on) for plan step ``step``, at ``pos_ned_m`` (world NED metres, the scenario frame)."""

    uav: int
    step: int
    time_s: float
    pos_ned_m: tuple[float, float, float]

    def as_dict(self) -> dict[str, Any]:
        return {"uav": self.uav, "time_s": self.time_s, "step": self.step, "pos_ned_m": list(self.pos_ned_m)}


def planned_failures(scenario: Scenario, failure_steps: np.ndarray, n_vehicles: int) -> tuple[PlannedFailure, ...]:
    """The plan ``failure_steps`` ((U,) int, -1 for a UAV that does not fail: one world's row of
    ``WorldState.uav_failure_step``) for a server flying ``n_vehicles``, by time."""
    steps = np.asarray(failure_steps).reshape(-1)
    out = []
    for uav, step in enumerate(steps.tolist()):
        if step == NO_FAILURE:
            continue
        if uav >= n_vehicles:
            log.warning("scenario '%s' plans UAV %d to fail at step %d, but only %d vehicles fly: left out",
                        scenario.name, uav, step, n_vehicles)
            continue
        out.append(PlannedFailure(uav, int(step), int(step) * scenario.space.step_s))
    return tuple(sorted(out, key=lambda f: (f.time_s, f.uav)))
