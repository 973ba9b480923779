"""One decision step of a deployed UAV: team knowledge and tracks in, a safe NED velocity out.

The observation is built by :func:`sim.observation.build_observations`, the very function
training uses, from the agent's own inputs converted to the world frame:

- own position (local NED m -> world units) and velocity (m/s -> world units per step);
- tracked obstacles (the Kalman tracks, predicted to decision time);
- team knowledge: found targets, the merged visit grid, peers' positions;
- the step count since the mission started.

The policy acts through the contract (:class:`policy.runtime.contract.DeployablePolicy`):
``act(obs, state) -> (action, next state)``; the maker carries the state from one decision to
the next (across a relink too: it lives as long as the process; a restarted agent starts from
the policy's zeros). Its action becomes a world displacement per step through the scenario's
action set, then a NED velocity in m/s, then passes the safety layer
(:mod:`sitl_bridge.agent.safety`).

A policy that keeps its own picture of the team (the scripted baselines flown by one UAV,
:mod:`sitl_bridge.agent.baseline_policy`) has a ``see_team(inputs)`` method: the maker hands it
the step's :class:`DecisionInputs` (own state, tracks, the team map, the peers heard) just
before ``act``, inside the same guard and the same time budget.

The run-time guard: a decision whose policy raised (any exception, among them
:class:`policy.runtime.errors.PolicyRuntimeError` for NaN outputs or a foreign policy's bad
result), returned an action outside the action set or a non-finite state, or took longer than
``decision_budget_s``, is *refused*: the decision is a hold (a zero velocity),
``Decision.refusal`` says why, the state is left as it was, and ``refusals`` counts it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from policy.runtime.loading import as_deployable
from sim.actions import action_set_for
from sim.geo import ned_m_to_world, world_to_ned_m
from sim.observation import ObservationInputs, build_observations
from sim.peer_pool import peer_pool_features
from sim.scenario import Scenario
from sitl_bridge.agent.safety import ObstacleEstimate, PeerEstimate, SafetyConfig, apply_safety
from sitl_bridge.agent.team import HeardPeers

#: What the agent flies: a :class:`DeployablePolicy`, a numpy ``PolicyRuntime``, or an object with
#: the older memoryless ``act(obs, greedy, rng, agent_index)`` (see ``policy.runtime.loading.as_deployable``).
Policy = Any


@dataclass
class DecisionInputs:
    """Everything one decision needs (local NED metres and m/s; visits in the scenario grid).

    visits: (gx, gy, gz) team visit counts; found_targets: how many the team has found;
    heard: the peers' last messages as sent and who was heard this step (None: not given).
    """

    pos_ned_m: np.ndarray
    vel_ned_m_s: np.ndarray
    obstacles: list[ObstacleEstimate]
    peers: list[PeerEstimate]
    visits: np.ndarray
    found_targets: int
    step: int
    heard: HeardPeers | None = None


@dataclass
class Decision:
    """The outcome: the raw action, the policy's velocity and the safe one (m/s NED).

    refusal: why the policy's decision was refused (then ``action`` is -1 and the velocity a
    hold), None when it was flown.
    """

    action: np.ndarray
    policy_vel_ned_m_s: np.ndarray
    safe_vel_ned_m_s: np.ndarray
    safety_fired: list[str] = field(default_factory=list)
    observation: np.ndarray | None = None
    refusal: str | None = None


def safety_config_for(scenario: Scenario, max_speed_m_s: float | None = None,
                      fence_margin_m: float = 1.0, brake_accel_m_s2: float | None = None) -> SafetyConfig:
    """Safety limits from the scenario: the space is the geofence, d_s the avoid distance;
    ``brake_accel_m_s2``: the vehicle's acceleration for the braking model (None: the world's
    instant velocity change, :mod:`sitl_bridge.agent.safety`)."""
    mpu = scenario.space.meters_per_unit
    uav = scenario.uav
    corner = world_to_ned_m(np.asarray(scenario.space.size), mpu)
    lo = np.minimum(0.0, corner)
    hi = np.maximum(0.0, corner)
    return SafetyConfig(
        max_speed_m_s=max_speed_m_s if max_speed_m_s is not None else scenario.speed_m_s,
        avoid_distance_m=scenario.uav.avoid_distance * mpu,
        separation_m=max(scenario.uav.separation * mpu, 0.0) * 1.5,
        fence_min_ned=tuple(lo),
        fence_max_ned=tuple(hi),
        fence_margin_m=fence_margin_m,
        horizon_s=scenario.space.step_s,
        peer_reflex_m=(uav.separation + uav.avoid_distance) * mpu if uav.peer_reflex else None,
        brake_accel_m_s2=brake_accel_m_s2,
    )


class DecisionMaker:
    """Builds the observation, asks the policy and applies the safety layer for UAV ``uav``.

    decision_budget_s: the longest a policy's ``act`` may take (wall seconds; None: no limit),
    the decision period at the swarm's speed (the runner passes it).
    """

    def __init__(self, scenario: Scenario, policy: Policy, uav: int, safety: SafetyConfig | None = None,
                 greedy: bool = True, seed: int = 0, decision_budget_s: float | None = None) -> None:
        self.scenario = scenario
        self.policy = as_deployable(policy, scenario)
        see_team = getattr(policy, "see_team", None)
        self._see_team = see_team if callable(see_team) else None
        self.state = self.policy.initial_state()
        self.decision_budget_s = decision_budget_s
        self.refusals = 0
        self.uav = uav
        self.safety = safety or safety_config_for(scenario)
        self.action_set = action_set_for(scenario.uav.action_set)
        self.greedy = greedy
        # one stream per UAV: agents of a swarm share the seed but not their draws
        self.rng = np.random.default_rng(np.random.SeedSequence([seed, uav]))
        self._mpu = scenario.space.meters_per_unit
        self._step_s = scenario.space.step_s

    def observation(self, inp: DecisionInputs) -> np.ndarray:
        """The policy's observation (D,) float32 for these inputs: the layout's, followed by the
        pooled peers for a policy whose contract asks for them (the advice, if any, the policy's
        advisor appends)."""
        mpu, step_s = self._mpu, self._step_s
        own = ned_m_to_world(inp.pos_ned_m, mpu)[None]
        vel = ned_m_to_world(inp.vel_ned_m_s, mpu)[None] * step_s
        n_obs = len(inp.obstacles)
        obs_pos = ned_m_to_world(np.array([o.pos_ned_m for o in inp.obstacles]).reshape(n_obs, 3), mpu)
        obs_vel = ned_m_to_world(np.array([o.vel_ned_m_s for o in inp.obstacles]).reshape(n_obs, 3), mpu) * step_s
        peers = ned_m_to_world(np.array([p.pos_ned_m for p in inp.peers]).reshape(len(inp.peers), 3), mpu)
        inputs = ObservationInputs(
            own_pos=own, own_vel=vel,
            obstacle_pos=obs_pos[None], obstacle_vel=obs_vel[None],
            obstacle_radius=np.array([o.radius_m / mpu for o in inp.obstacles]).reshape(1, n_obs),
            obstacle_valid=np.ones((1, n_obs), bool),
            peer_pos=peers[None], peer_valid=np.ones((1, len(inp.peers)), bool),
            visits=inp.visits[None].astype(np.int32), grid_index=np.zeros(1, np.int64),
            found_fraction=np.array([inp.found_targets / max(self.scenario.n_targets, 1)], float),
            step=np.array([float(inp.step)]),
        )
        obs = build_observations(self.scenario, inputs)[0]
        if self.policy.contract.peer_pool:  # every peer heard, pooled (sim.peer_pool), before any advice
            pooled = peer_pool_features(self.scenario, own[0], peers, np.ones(len(inp.peers), bool))
            obs = np.concatenate([obs, pooled])
        return obs

    def decide(self, inp: DecisionInputs) -> Decision:
        """Observation -> policy (guarded, module docstring) -> NED velocity -> safety layer."""
        obs = self.observation(inp)
        t0 = time.perf_counter()
        try:
            if self._see_team is not None:
                self._see_team(inp)
            action, new_state = self.policy.act(obs, self.state, agent_index=self.uav, greedy=self.greedy,
                                                rng=self.rng)
            action = np.asarray(action)
            problem = self._check_result(action, np.asarray(new_state))
        except Exception as exc:  # the guard: a policy must never take the agent down
            problem = f"{type(exc).__name__}: {exc}"
        elapsed_s = time.perf_counter() - t0
        if problem is None and self.decision_budget_s is not None and elapsed_s > self.decision_budget_s:
            problem = f"act took {elapsed_s * 1e3:.0f} ms, longer than the decision period " \
                      f"({self.decision_budget_s * 1e3:.0f} ms)"
        if problem is not None:
            return self._refuse(inp, obs, problem)
        self.state = np.asarray(new_state, np.float32)
        displacement = self.action_set.displacement(action[None], self.scenario.uav.speed)[0]
        vel = world_to_ned_m(displacement, self._mpu) / self._step_s
        result = apply_safety(inp.pos_ned_m, vel, inp.obstacles, inp.peers, self.safety, inp.vel_ned_m_s)
        return Decision(action=action, policy_vel_ned_m_s=vel, safe_vel_ned_m_s=result.vel_ned_m_s,
                        safety_fired=result.fired, observation=obs)

    def reset_state(self) -> None:
        """Back to the policy's initial (zero) state, as at the start of a mission."""
        self.state = self.policy.initial_state()

    def _check_result(self, action: np.ndarray, state: np.ndarray) -> str | None:
        """Why a policy's (action, next state) cannot be flown, or None."""
        n = self.action_set.n
        if n is not None:
            if action.shape != () or not np.issubdtype(action.dtype, np.integer) or not 0 <= int(action) < n:
                return f"action {action!r} is not an index of action set {self.action_set.name!r} (0..{n - 1})"
        elif action.shape != (3,) or not np.all(np.isfinite(action.astype(np.float64))):
            return f"action {action!r} is not a finite (3,) velocity"
        if state.shape != self.state.shape or not np.all(np.isfinite(state.astype(np.float64))):
            return f"next state of shape {state.shape} (or non-finite), expected {self.state.shape} finite values"
        return None

    def _refuse(self, inp: DecisionInputs, obs: np.ndarray, why: str) -> Decision:
        """A hold: a zero velocity (through the safety layer, whose rules, like the world's, act
        on moves only, so it stays a hold); the state stays as it was."""
        self.refusals += 1
        hold = np.zeros(3)
        result = apply_safety(inp.pos_ned_m, hold, inp.obstacles, inp.peers, self.safety, inp.vel_ned_m_s)
        return Decision(action=np.int64(-1), policy_vel_ned_m_s=hold, safe_vel_ned_m_s=result.vel_ned_m_s,
                        safety_fired=result.fired, observation=obs, refusal=why)
