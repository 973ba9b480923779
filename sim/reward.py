"""The paper's reward, equations 10-19, per UAV and per step.

    r_f = n_f * r0 (+ r1 when the team has now found all n_t targets)          (10)
    r_s = -log(n_p + 1)                                                        (11)
    r_c = r2 [moved] + kappa1 * r3 + kappa2 * r4                                (12-15)
    r_o = r5 when the UAV crossed the border and was reset                     (16)
    r_T = kappa3 * r6, kappa3 = 1 once the step index exceeds T                (17-18)
    r   = delta1 r_f + delta2 r_s + delta3 r_c + delta4 r_o + delta5 r_T       (19)

Readings where the paper is ambiguous (also in the README):

- n_f is the number of targets this UAV found *this step* (a running total would pay every
  step after a find and reward delaying the last one); r1 is paid to every UAV of the team in
  the step the last target is found (the team's found count is shared).
- n_p is the team's visit count of the cell the UAV enters, before this step's visits.
- r2 is paid for every step the UAV moves (hovering, or a border reset, moves nothing).
- A UAV-UAV collision counts as kappa2 = 1 like an obstacle collision. A crashed UAV earns 0
  from the step after its crash.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.scenario import Reward
from sim.world import StepEvents


@dataclass(frozen=True)
class RewardTerms:
    """The five terms of eq. 19 before weighting, each (E,U)."""

    r_f: np.ndarray
    r_s: np.ndarray
    r_c: np.ndarray
    r_o: np.ndarray
    r_T: np.ndarray


def reward_terms(constants: Reward, events: StepEvents, step_index: np.ndarray, time_limit_steps: int,
                 active_before: np.ndarray, ablate_avoidance: bool = False) -> RewardTerms:
    """Unweighted terms for one step.

    step_index (E,) is the 1-based index of the step just taken; active_before (E,U) the UAVs
    that were flying at its start. ``ablate_avoidance`` drops r3 and r4 (the paper's Figure 8).
    """
    r_f = events.new_targets * constants.r0
    r_f += events.all_found_now[:, None] * constants.r1
    r_s = np.log(events.visit_count + 1.0)
    np.negative(r_s, out=r_s)
    r3 = 0.0 if ablate_avoidance else constants.r3
    r4 = 0.0 if ablate_avoidance else constants.r4
    r_c = events.moved * constants.r2
    r_c += events.reflex * r3
    r_c += events.collided * r4
    r_o = events.border * constants.r5
    r_T = ((step_index > time_limit_steps) * constants.r6)[:, None] * np.ones(r_f.shape)
    if not active_before.all():  # crashed UAVs earn nothing
        mask = active_before.astype(np.float64)
        for term in (r_f, r_s, r_c, r_o, r_T):
            np.multiply(term, mask, out=term)
    return RewardTerms(r_f=r_f, r_s=r_s, r_c=r_c, r_o=r_o, r_T=r_T)


def combine(constants: Reward, terms: RewardTerms) -> np.ndarray:
    """Eq. 19: the weighted sum, (E,U)."""
    d1, d2, d3, d4, d5 = constants.delta
    total = d1 * terms.r_f
    total += d2 * terms.r_s
    total += d3 * terms.r_c
    total += d4 * terms.r_o
    total += d5 * terms.r_T
    return total
