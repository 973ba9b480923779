"""The paper's search environment, batched over ``n_envs`` worlds stepped in one numpy call.

Contract (the env's spec; the PettingZoo wrapper in :mod:`sim.pettingzoo_env` builds on it):

- ``reset()`` -> obs (E, U, D) float32, D = ``obs_dim`` (layout :mod:`sim.observation`).
- ``step(actions)`` -> ``(obs, reward, terminated, truncated, info)``:
  actions (E, U) int for discrete action sets or (E, U, 3) float world units/step for
  ``continuous``; reward (E, U) float32, eq. 19 per UAV; terminated (E,) the team found all
  targets (or every UAV crashed or failed); truncated (E,) ``max_steps`` reached.
- With ``autoreset=True`` (default) ended worlds restart at once: their rows of ``obs`` are
  the first observation of the next episode and ``info["episode"]`` holds the metrics of
  the episodes that just ended (1-D arrays keyed as in :class:`EpisodeTracker`).
- ``info["active"]`` (E, U): UAVs flying at the start of the step (crashed UAVs, and UAVs
  failing as planned at its start, are ignored); ``info["failed"]`` (E, U) bool: UAVs that have
  failed as planned (``[attrition]``, :mod:`sim.attrition`) in the episode this step belongs
  to (read before an autoreset).
- ``state``: the :class:`~sim.state.WorldState`, for baselines, plots and tests (read only;
  its arrays may be updated in place by the next step: copy what you keep).
- ``last_events``: the :class:`~sim.world.StepEvents` of the last step (None after a reset).

Backends (``backend=``): ``"numpy"`` is the reference; ``"compiled"`` runs the same step and
observation through numba kernels (:mod:`sim.compiled`, the ``fast`` extra), giving the same
observations, rewards, flags, info, metrics and state bit for bit and drawing the same random
numbers; ``"auto"`` (default) picks compiled when numba imports and ``n_envs`` is at most
:data:`sim.compiled.AUTO_MAX_ENVS`, else numpy. ``env.backend`` names the one in use.

Limited radio (``[comm]``, :mod:`sim.comm`): each UAV's observation reads its own team map,
found set and heard peers (``env.radio``); the radio's numpy code runs on both backends, each
backend's observation reads it.

Seeding: one ``numpy.random.Generator`` from ``seed`` drives layouts, motion and sensing, so
the same seed and actions give the same trajectory.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sim.actions import ActionSet, action_set_for
from sim.comm import TeamRadio
from sim.compiled import resolve_backend
from sim.layout import reset_worlds
from sim.metrics import EpisodeTracker
from sim.observation import ObservationInputs, build_observations, observation_layout
from sim.observation import _constants as observation_constants
from sim.reward import combine, reward_terms
from sim.scenario import Scenario
from sim.sensing import sense_obstacles
from sim.state import WorldState, allocate_state
from sim.visits import VisitViews
from sim.world import StepEvents, step_world


class SearchEnv:
    """Batched multi-UAV target search (see the module docstring for the contract)."""

    def __init__(self, scenario: Scenario, n_envs: int = 1, seed: int = 0, *,
                 ablate_avoidance: bool = False, autoreset: bool = True, backend: str = "auto") -> None:
        self.scenario = scenario
        self.n_envs = int(n_envs)
        self.n_uav = scenario.n_uav
        self.action_set: ActionSet = action_set_for(scenario.uav.action_set)
        self.layout = observation_layout(scenario)
        self.obs_dim = self.layout.dim
        self.ablate_avoidance = ablate_avoidance
        self.autoreset = autoreset
        self.rng = np.random.default_rng(seed)
        self.state: WorldState = allocate_state(scenario, self.n_envs)
        self.tracker = EpisodeTracker(self.n_envs, self.n_uav, scenario)
        self._last_events: StepEvents | None = None
        E, U = self.n_envs, self.n_uav
        self._action_shape = (E, U) if self.action_set.is_discrete else (E, U, 3)
        self._peer_index = np.array([[j for j in range(U) if j != i] for i in range(U)], dtype=np.int64)
        self._peer_index = self._peer_index.reshape(U, max(U - 1, 0))
        # Observation rows are built UAV-major (row u*E + e), the order of world-last state.
        self._grid_index = np.tile(np.arange(E), U)
        # The visit grid's views the observation reads, kept in step with state.visits.
        self._visit_views = VisitViews(E, scenario.space.grid_shape)
        # Limited radio (``[comm]``): each UAV's own team knowledge feeds its observation.
        self.radio: TeamRadio | None = TeamRadio(scenario, E) if scenario.comm is not None else None
        self._backend_requested = backend
        self._start_backend()

    def _start_backend(self) -> None:
        """Resolve ``backend`` and build the compiled stepper if it is the one."""
        self.backend = resolve_backend(self._backend_requested, self.n_envs, self.layout)
        self._compiled: Any = None
        self._compiled_events = False  # the compiled step's events are newer than _last_events
        if self.backend == "compiled":
            from sim.compiled.stepper import CompiledStepper

            self._compiled = CompiledStepper(self.scenario, self.n_envs, self.action_set, self.layout, self.tracker,
                                             self._visit_views, self.ablate_avoidance)

    def __getstate__(self) -> dict[str, Any]:
        """Pickle (training checkpoints) without the compiled stepper: the unpickling process
        chooses its backend again, so a checkpoint resumes with or without numba."""
        state = self.__dict__.copy()
        state["_last_events"] = self.last_events
        for derived in ("_compiled", "_compiled_events", "backend"):
            state.pop(derived, None)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        state = dict(state)
        if "last_events" in state:  # pickled before the backends existed
            state["_last_events"] = state.pop("last_events")
        state.setdefault("_backend_requested", "auto")
        self.__dict__.update(state)
        self._visit_views.resync(self.state.visits)  # the compiled kernels keep only its public views
        self._start_backend()

    @property
    def last_events(self) -> StepEvents | None:
        """The events of the last step (None after a reset)."""
        if self._compiled_events:
            self._last_events = self._compiled.events()
            self._compiled_events = False
        return self._last_events

    # ------------------------------------------------------------------ public API
    def reset(self, seed: int | None = None) -> np.ndarray:
        """Start every world afresh; returns obs (E, U, D)."""
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        every = np.arange(self.n_envs)
        reset_worlds(self.scenario, self.state, every, self.rng)
        self.tracker.reset(every)
        self._visit_views.reset(every)
        if self.radio is not None:
            self.radio.reset(every)
        self._last_events, self._compiled_events = None, False
        return self.observe()

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Advance every world one step (see the module docstring)."""
        actions = np.asarray(actions)
        if actions.shape != self._action_shape:
            raise ValueError(f"actions must have shape {self._action_shape}, got {actions.shape}")
        st = self.state
        if self._compiled is not None:
            reward, terminated, truncated, active_before, n_ended = self._compiled.step(st, actions, self.rng)
            self._compiled_events = True
        else:
            reward, terminated, truncated, active_before = self._step_numpy(actions)
            n_ended = int(np.logical_or(terminated, truncated).any())
        info: dict[str, Any] = {"active": active_before, "failed": st.uav_failed.copy()}
        if self.radio is not None:
            events = self.last_events
            assert events is not None
            self.radio.after_step(st, events, active_before, self.rng)
        if n_ended:
            done = np.flatnonzero(terminated | truncated)
            info["episode"] = self.tracker.finish(done, st)
            if self.autoreset:
                reset_worlds(self.scenario, st, done, self.rng)
                self.tracker.reset(done)
                self._visit_views.reset(done)
                if self.radio is not None:
                    self.radio.reset(done)
        obs = self.observe()
        return obs, reward, terminated, truncated, info

    def _step_numpy(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The reference step up to the episode ends: reward (E,U) float32, terminated,
        truncated (E,), active_before (E,U)."""
        scenario, st = self.scenario, self.state
        displacement = self.action_set.displacement(actions, scenario.uav.speed)
        active_before = st.uav_active.copy(order="K")
        events = step_world(scenario, st, displacement, self.rng, reflex_enabled=not self.ablate_avoidance)
        assert events.failed is not None
        active_before &= ~events.failed  # a UAV failing at the start of the step does not fly it
        self._last_events = events
        assert events.cell is not None
        first_visit = events.visit_count == 0
        first_visit &= active_before
        self._visit_views.entered(st.visits, events.cell, first_visit)
        terms = reward_terms(scenario.reward, events, st.step, scenario.episode.time_limit_steps,
                             active_before, self.ablate_avoidance)
        reward = combine(scenario.reward, terms)
        self.tracker.record(events, reward, st, active_before)
        terminated = st.target_found.all(axis=1)
        terminated |= ~np.logical_or.reduce(st.uav_active, axis=1)
        truncated = st.step >= scenario.episode.max_steps
        truncated &= ~terminated
        return reward.astype(np.float32), terminated, truncated, active_before

    def peer_view(self) -> tuple[np.ndarray, np.ndarray]:
        """The peers each UAV receives now, as its observation's team parts do: peer_pos
        (E, U, U, 3) world units (row u, column p: where u places p) and peer_valid (E, U, U)
        bool (never a UAV itself). Without a radio every other active UAV where it is; with one
        (``[comm]``) the peers u heard, where it heard them (:class:`sim.comm.TeamRadio`)."""
        E, U = self.n_envs, self.n_uav
        not_self = ~np.eye(U, dtype=bool)
        st = self.state
        if self.radio is None:
            return np.broadcast_to(st.uav_pos[:, None], (E, U, U, 3)), st.uav_active[:, None, :] & not_self
        return self.radio.peer_pos, self.radio.peer_present & not_self

    def observe(self) -> np.ndarray:
        """Observations of the current state, (E, U, D) float32 (radar is sampled here)."""
        if self._compiled is not None:
            return self._compiled.observe(self.state, self.rng, self.radio)
        E, U = self.n_envs, self.n_uav
        st = self.state
        det = sense_obstacles(self.scenario, st, self.rng)
        B, O = E * U, det.valid.shape[2]
        rows = self._grid_index
        found = np.add.reduce(st.target_found, axis=1) / max(st.target_found.shape[1], 1)
        peers = self._peer_index.T  # (P, U)
        team: dict[str, np.ndarray] = dict(
            peer_pos=_rows_last(st.uav_pos.T[:, peers], (3, U - 1, B)),
            peer_valid=_rows_last(st.uav_active.T[peers], (U - 1, B)),
            visits=st.visits, grid_index=rows, found_fraction=found.take(rows),
            visit_code=self._visit_views.code, unvisited_slabs=self._visit_views.slabs,
            unvisited_blocks=self._visit_views.blocks,
        ) if self.radio is None else self.radio.observation_parts(self._peer_index,
                                                                  observation_constants(self.scenario).dir_matrix)
        inputs = ObservationInputs(
            own_pos=_rows_last(st.uav_pos.T, (3, B)), own_vel=_rows_last(st.uav_vel.T, (3, B)),
            obstacle_pos=_rows_last(det.position.T, (3, O, B)), obstacle_vel=_rows_last(det.velocity.T, (3, O, B)),
            obstacle_radius=_rows_last(det.radius.T, (O, B)), obstacle_valid=_rows_last(det.valid.T, (O, B)),
            step=st.step.take(rows), **team,
        )
        obs = build_observations(self.scenario, inputs)  # (U*E, D), row u*E + e
        return np.ascontiguousarray(obs.reshape(U, E, self.obs_dim).transpose(1, 0, 2))


def _rows_last(world_last: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """A world-last array (..., U, E) as builder input with rows u*E + e: reshaped to
    ``shape`` (..., B) and given back in the builder's (B, ...) axis order."""
    return world_last.reshape(shape).T
