"""Motion models of obstacles and targets: their names and the integer codes the state stores.

The one list of these names: scenarios validate against it (:mod:`sim.scenario`), the state
stores the codes (:mod:`sim.state`), the numpy motion (:mod:`sim.motion`) and the compiled
kernels (:mod:`sim.compiled.step_kernel`) branch on them.
"""

from __future__ import annotations

#: Code stored in ``obstacle_motion`` / ``target_motion`` for each motion model.
MOTION_CODES = {"static": 0, "bounce": 1, "patrol": 2, "random_walk": 3, "evasive": 4}
#: Motion models an obstacle may have.
OBSTACLE_MOTIONS = ("static", "bounce", "patrol", "random_walk")
#: Motion models a target may have.
TARGET_MOTIONS = ("static", "bounce", "random_walk", "evasive")
#: Motion models whose heading turns by seeded Gaussian noise each step (one (3,) normal draw
#: per object and step: an evasive target turns its wander heading whether it flees or not).
TURNING_MOTIONS = ("random_walk", "evasive")
