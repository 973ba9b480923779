"""``--policy lawnmower`` (and ``herding-sweep``, ``drift-sweep``, ``pooled-sweep``) for a deployed agent: the
lawnmower baseline's lanes (or those of its other lane patterns), flown by one UAV.

The learned policies are trained for a team size (``large.npz``: 8 UAVs); a scenario with more
starts (``swarm32``) still needs a searcher that flies through the agent's decision path
(observation -> policy -> safety layer -> setpoint), so that what a swarm of that size costs
can be measured. :class:`LaneSweepPolicy` is that searcher: UAV i follows its own strip of
the lawnmower's plan (:func:`policy.baselines.sweep_plan.plan_sweep`, the same lanes the
``lawnmower`` baseline flies in ``swarmsearch eval``), leg by leg with the baseline's
:func:`~policy.baselines.steering.leg_displacement`, looping at the end of the sweep, and
around obstacles with the baseline's detour (:class:`~policy.baselines.steering.Steering`: a
move is safe when one step ahead it keeps ``avoid_distance + margin`` from every known
obstacle's surface). It reads only its observation (:mod:`sim.observation`): its position
(``own_pos``: ``position / size * 2 - 1``), its last move (``own_vel``) and the tracked
obstacles (``obstacles``: the K nearest, relative position and velocity, surface distance,
from which the radius follows; one clipped at the radar range is too far to matter), which it
hands the steering as a one-UAV world (:class:`OwnView`), so it is an ordinary
:class:`~sitl_bridge.agent.decision.Policy`. The baseline steers around peers too, and so does
this one, around the nearest peers of its observation (the steering's rule for a peer dead
ahead: pass it on the right); the agent's safety layer keeps the separation whatever the policy
asks. The detour matters more here than in the simulator: a multicopter at cruise speed needs
a few metres to stop (about 2.7 m from 4 m/s at 3 m/s^2), more than the reflex's
``avoid_distance`` (eq. 14, which the safety layer keeps, as the world does); the steering's
margin grows by half the braking distance at cruise speed
(:meth:`LaneSweepPolicy.braking_distance`; the whole of it leaves no room to side-step a large
obstacle). A waypoint it cannot reach counts as reached once the UAV has passed level with it
(``stall_steps`` decisions without progress), and one it has not come closer to in
``GIVE_UP_STALLS`` times ``stall_steps`` decisions (a detour that keeps leading back into the
obstacle's shadow) is given up: the plan goes on with the next leg.

Following a lane with a real vehicle's lag. The baseline follows its legs from the UAV's
position, which in the simulator moves exactly one step per decision. A multicopter keeps
moving after a command changes (a velocity lag, acceleration limits, a vertical speed cap):
followed from where it is, a cross-track correction overshoots the lane by more than the
baseline's half-step tolerance and the UAV swings across it for good (measured on the server's
dynamics: a tenth of the cruise speed along the lane). So the legs are followed from where the
vehicle would come to rest if it braked now (:meth:`LaneSweepPolicy.resting_point`, from the
observation's ``own_vel``); the steering still checks moves from where it is.

Losing a peer. As the baseline (:meth:`policy.baselines.lawnmower.Lawnmower._replan_after_losses`):
the agent's runner calls :meth:`LaneSweepPolicy.plan_over` (the :class:`TeamAwarePolicy` hook)
with the UAVs it still counts as members, where they are (a lost peer: where its last team
message put it) and the decision step; the policy keeps the whole team's plan, hands the lost
UAV's unswept lanes to the survivors next to it (:func:`policy.baselines.lane_handover.hand_over`,
the baseline's own call), and flies its own row of the result, so a helper flies its share after
its first sweep and every other UAV flies on as planned; the loops after the first sweeps are
planned again over the members (:func:`policy.baselines.lane_handover.after_losses`). Which peers
are lost the runner learns from the bus (:class:`sitl_bridge.agent.team_losses.TeamLosses`),
so each survivor plans from what it heard;
the handover depends only on what they all know alike (the plan, the step, the lost UAV's last
position), so survivors that heard of the loss a step apart agree on it to within a step's flight.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from policy.baselines.lane_handover import after_losses, team_plan
from policy.baselines.steering import Steering, leg_displacement
from policy.baselines.sweep_plan import FALLBACK_WARNING, SweepPlan, can_fly, pattern_flown, plan_sweep
from sim.actions import ActionSet, action_set_for
from sim.geo import ned_m_to_world, world_to_ned_m
from sim.observation import K_OBSTACLES, M_PEERS, observation_layout
from sim.scenario import Scenario
from sim.state import WorldState, allocate_state
from sim.vehicle import MulticopterLimits, stopping_point_ned_m

log = logging.getLogger(__name__)

#: The baseline steering's own clearance margin, world units, beside avoid_distance.
STEERING_MARGIN = 0.1
#: Stalls (of ``stall_steps`` decisions each) after which an unreachable waypoint is given up.
GIVE_UP_STALLS = 4
#: Policy names the agent resolves to :class:`LaneSweepPolicy` instead of a policy file, with the
#: lane pattern each flies (:data:`policy.baselines.sweep_plan.SWEEP_PATTERNS`).
SWEEP_PATTERN_OF = {"lawnmower": "coverage", "herding-sweep": "herding", "drift-sweep": "drift",
                    "pooled-sweep": "pooled"}
SWEEP_POLICY_NAMES = tuple(SWEEP_PATTERN_OF)


@runtime_checkable
class TeamAwarePolicy(Protocol):
    """A policy that plans over the team it is told of: ``members`` (U,) bool, the UAVs still
    searching (this one among them); ``positions_world`` (U, 3) world units, where each is now
    (a lost one: where it was last known); ``step`` the decision step (steps since the search
    began, the env's step in the simulator)."""

    def plan_over(self, members: np.ndarray, positions_world: np.ndarray, step: int) -> None: ...


@dataclass
class OwnView:
    """One world as this UAV sees it, as :class:`~policy.baselines.steering.Steering` reads a batch
    of worlds (:class:`policy.baselines.base.TeamWorld`): ``state`` holds this UAV (row 0) and the
    nearest peers of its observation (rows 1..M: position, zero move, active when present), (1,
    1 + M, 3) world units and units/step, and the obstacles it tracks ((1, O, 3) positions and
    velocities per step, (1, O) radii); the rest of the state is unused."""

    scenario: Scenario
    action_set: ActionSet
    state: WorldState
    n_envs: int = 1
    n_uav: int = 1 + M_PEERS


def observed_peers(obs: np.ndarray, scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """The peers of an observation's ``peers`` slice (:mod:`sim.observation`): relative positions
    (M, 3) world units (the slots' ``rel / size``) and present flags (M,) bool."""
    feats = np.asarray(obs, float)[observation_layout(scenario).slice("peers")].reshape(M_PEERS, 8)
    return feats[:, 0:3] * np.asarray(scenario.space.size, float), feats[:, 7] > 0.5


def tracked_obstacles(obs: np.ndarray, scenario: Scenario) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The obstacles of an observation's ``obstacles`` slice, relative to the own position:
    (rel positions (O, 3) world units, velocities (O, 3) units/step, radii (O,)), the present
    ones whose surface distance is inside the radar range (its feature not clipped)."""
    radar, speed = scenario.uav.radar_range, scenario.uav.speed
    feats = np.asarray(obs, float)[observation_layout(scenario).slice("obstacles")].reshape(K_OBSTACLES, 8)
    keep = (feats[:, 7] > 0.5) & (np.abs(feats[:, 6]) < 1.0 - 1e-6)
    rel, vel, surface = feats[keep, 0:3] * radar, feats[keep, 3:6] * speed, feats[keep, 6] * radar
    return rel, vel, np.linalg.norm(rel, axis=1) - surface


class LaneSweepPolicy:
    """UAV ``uav``'s looping lawnmower lanes over ``scenario``; see the module docstring.
    ``pattern``: the lanes' layout (``coverage``: ``--policy lawnmower``; ``herding``:
    ``--policy herding-sweep``, :mod:`policy.baselines.herding_sweep`; ``drift``: ``--policy
    drift-sweep``, :mod:`policy.baselines.drift_sweep`; ``pooled``: ``--policy pooled-sweep``,
    :mod:`policy.baselines.pooled_sweep`)."""

    def __init__(self, scenario: Scenario, uav: int, stall_steps: int = 8, pattern: str = "coverage") -> None:
        self.scenario = scenario
        self.uav = uav
        self.pattern = pattern
        self.action_set = action_set_for(scenario.uav.action_set)
        if pattern_flown(pattern, self.action_set) != pattern:
            log.warning(FALLBACK_WARNING, pattern, scenario.uav.action_set, scenario.name)
        self.team = team_plan(plan_sweep(scenario, self.action_set, pattern=pattern),
                              np.asarray(scenario.uav.starts, float), 0)
        self._members = np.ones(scenario.n_uav, bool)
        self.waypoints, self.wrap_to = self.team.waypoints[uav], self.team.wrap_to[uav]
        self.index = 0
        self.origin = np.asarray(scenario.uav.starts[uav], float)
        self.can_south = can_fly(self.action_set, (0.0, -1.0, 0.0))
        self.stall_steps = stall_steps
        self._best_remaining = np.inf
        self._stalled = 0
        layout = observation_layout(scenario)
        self._own, self._own_vel = layout.slice("own_pos"), layout.slice("own_vel")
        self._size = np.asarray(scenario.space.size, float)
        self._view = OwnView(scenario, self.action_set, allocate_state(scenario, 1))
        self._own_row = np.zeros((1, 1 + M_PEERS), bool)  # the steering's row of this UAV
        self._own_row[0, 0] = True
        self._limits = MulticopterLimits()  # PX4's defaults, what the simulated autopilot flies
        self.steering = Steering(self._view, margin=STEERING_MARGIN + 0.5 * self.braking_distance())

    def plan_over(self, members: np.ndarray, positions_world: np.ndarray, step: int) -> None:
        """The team is now ``members`` (:class:`TeamAwarePolicy`): each newly lost UAV's unswept
        lanes handed over and the loops planned again over the members (module docstring)."""
        members = np.asarray(members, bool).reshape(self.scenario.n_uav)
        positions = np.asarray(positions_world, float).reshape(self.scenario.n_uav, 3)
        if not members[self.uav]:
            raise ValueError(f"UAV {self.uav} plans over a team it is not a member of: {members.tolist()}")
        newly = np.flatnonzero(self._members & ~members).tolist()
        if newly:
            before = self.team
            self.team = after_losses(before, newly, positions, members, int(step), self.scenario.uav.speed,
                                     self._sweep_from)
            self.waypoints, self.wrap_to = self.team.waypoints[self.uav], self.team.wrap_to[self.uav]
            own_end = before.cycle_end[self.uav]
            if self.index >= own_end:  # past its first sweep: on to its share or its new loop, from here
                self.index, self.origin = own_end, positions[self.uav].copy()
                self._best_remaining, self._stalled = np.inf, 0
                self.steering.clear(self._own_row)
            log.info("uav %d: lost uav(s) %s; %d waypoints of their lanes taken over here, loops planned over "
                     "UAVs %s", self.uav, newly, self.team.cycle_end[self.uav] - own_end,
                     np.flatnonzero(members).tolist())
        self._members = members.copy()

    def _sweep_from(self, starts: np.ndarray, members: np.ndarray) -> SweepPlan:
        """The team's sweep over ``members`` (U,) bool from ``starts`` (U, 3), this policy's layout."""
        return plan_sweep(self.scenario, self.action_set, starts=starts, members=members, pattern=self.pattern)

    def braking_distance(self) -> float:
        """World units a vehicle at cruise speed needs to stop at the horizontal acceleration
        limit (``v^2 / 2a``): what the steering's clearance grows by (module docstring)."""
        accel_m_s2 = float(np.asarray(self._limits.accel_xy_m_s2))
        return self.scenario.speed_m_s ** 2 / (2.0 * accel_m_s2) / self.scenario.space.meters_per_unit

    def resting_point(self, pos_world: np.ndarray, move_world: np.ndarray) -> np.ndarray:
        """Where the vehicle at ``pos_world`` (3,) moving ``move_world`` (3,) world units per step
        comes to rest if it brakes now (:func:`sim.vehicle.stopping_point_ned_m` at PX4's default
        acceleration limits), world units: the lanes are followed from there (module docstring)."""
        mpu, step_s = self.scenario.space.meters_per_unit, self.scenario.space.step_s
        rest = stopping_point_ned_m(world_to_ned_m(pos_world, mpu)[None],
                                    world_to_ned_m(move_world, mpu)[None] / step_s, self._limits)[0]
        return ned_m_to_world(rest, mpu)

    def position(self, obs: np.ndarray) -> np.ndarray:
        """Own position (3,) world units from the observation's ``own_pos`` slice."""
        return (np.asarray(obs, float)[self._own] + 1.0) * 0.5 * self._size

    def _advance(self) -> None:
        self.origin = self.waypoints[self.index].copy()
        self.index = self.wrap_to if self.index + 1 >= len(self.waypoints) else self.index + 1
        self._best_remaining, self._stalled = np.inf, 0
        self.steering.clear(self._own_row)  # a new leg: the old detour no longer applies

    def _own_view(self, obs: np.ndarray, pos: np.ndarray) -> OwnView:
        """This UAV, the peers and the obstacles of its observation, placed relative to ``pos``
        (the steering checks moves from where the UAV is), as the steering reads them
        (:class:`OwnView`)."""
        rel, vel, radius = tracked_obstacles(obs, self.scenario)
        peer_rel, present = observed_peers(obs, self.scenario)
        last_move = np.asarray(obs, float)[self._own_vel] * self.scenario.uav.speed
        uav_pos = np.vstack([pos[None], pos + peer_rel])[None]
        uav_vel = np.vstack([last_move[None], np.zeros((M_PEERS, 3))])[None]
        self._view.state = dataclasses.replace(
            self._view.state, uav_pos=uav_pos, uav_vel=uav_vel, uav_active=np.concatenate([[True], present])[None],
            obstacle_pos=(pos + rel)[None], obstacle_vel=vel[None], obstacle_radius=radius[None])
        return self._view

    def act(self, obs: np.ndarray, greedy: bool = True, rng: np.random.Generator | None = None,
            agent_index: int | None = None) -> np.ndarray:
        """The action (an index of the scenario's action set, or a (3,) velocity) toward the
        current waypoint; ``greedy``, ``rng`` and ``agent_index`` are ignored (deterministic,
        and the UAV was fixed at construction)."""
        here = self.position(obs)
        pos = self.resting_point(here, np.asarray(obs, float)[self._own_vel] * self.scenario.uav.speed)[None, None]
        speed = self.scenario.uav.speed
        for _ in range(3):  # skip legs already flown (they can be short)
            goal = self.waypoints[self.index][None, None]
            leg = leg_displacement(pos, self.origin[None, None], goal, speed, self.action_set.is_discrete,
                                   self.can_south)
            stuck = self._stalled >= self.stall_steps and bool(leg.passed[0, 0])
            stuck |= self._stalled >= GIVE_UP_STALLS * self.stall_steps
            if not (leg.arrived[0, 0] or stuck):
                break
            self._advance()
        remaining = float(leg.remaining[0, 0])
        self._stalled = 0 if remaining < self._best_remaining - 1e-6 else self._stalled + 1
        self._best_remaining = min(self._best_remaining, remaining)
        pad = np.zeros((1, M_PEERS, 3))  # the peers' rows: the steering's choice for them is not used
        choice = self.steering.choose(self._own_view(obs, pos[0, 0]), np.concatenate([leg.desired, pad], axis=1),
                                      np.concatenate([leg.forward, pad], axis=1))
        if self.action_set.is_discrete:
            return np.asarray(choice[0, 0], np.int64)
        return np.asarray(choice[0, 0], np.float32)


def is_sweep_policy(name: str | None) -> bool:
    """Whether ``--policy name`` names the deployed lawnmower rather than a policy file."""
    return name in SWEEP_POLICY_NAMES
