"""The compiled backend of :class:`sim.env.SearchEnv`: the Generator calls, buffers and kernel
calls of one step and one observation.

Random numbers are drawn here with exactly the reference's calls, shapes and order (see
:func:`sim.world.step_world`, :func:`sim.motion.move_objects`, :func:`sim.sensing.sense_obstacles`),
so one seed gives one stream whichever backend runs: per step the random walkers' normals
(obstacles, then targets), the target-detection uniforms; after any resets (numpy,
:func:`sim.layout.reset_worlds`) the radar's uniforms and noise. The kernels
(:mod:`sim.compiled.step_kernel`, :mod:`sim.compiled.observe_kernel`) take them as arrays.

Importing this module imports numba; :mod:`sim.compiled` decides whether to.
"""

from __future__ import annotations

import dataclasses
import operator

import numpy as np

from sim.actions import ActionSet
from sim.comm import TeamRadio
from sim.compiled import COMPILED_LAYOUT, layout_supported
from sim.compiled.observe_kernel import observe_worlds
from sim.compiled.step_kernel import (
    EventArrays,
    WorldArrays,
    baked_constants,
    discrete_displacement,
    motion_counts,
    step_worlds,
)
from sim.metrics import EpisodeTracker
from sim.motion_codes import MOTION_CODES
from sim.observation import K_OBSTACLES, M_PEERS, ObservationLayout
from sim.observation import _constants as _observation_constants
from sim.scenario import Scenario
from sim.sensing import standard_normal_f32
from sim.state import WorldState
from sim.visits import BLOCKS_PER_AXIS, VISIT_CODE_LUT, VisitViews
from sim.world import StepEvents

#: The state's arrays in :class:`WorldArrays` field order, as a plain tuple.
_world_arrays = operator.attrgetter(*WorldArrays._fields)
if WorldArrays._fields != tuple(f.name for f in dataclasses.fields(WorldState)):  # pragma: no cover - a dev error
    raise ImportError("sim.compiled.step_kernel.WorldArrays must list the fields of sim.state.WorldState in order")
#: Layout parts the observation kernel writes, in the order it takes their starts.
_PARTS = ("own_pos", "own_vel", "obstacles", "found_fraction", "time_fraction", "visit_patch", "unvisited_dir",
          "coverage_blocks", "peers")


class CompiledStepper:
    """Steps and observes the worlds of one env through the numba kernels.

    It writes in place into the env's state, its :class:`EpisodeTracker` sums and its
    :class:`VisitViews`; ``step`` returns fresh arrays, and :meth:`events` fresh copies of the
    last step's events, as the numpy path does."""

    def __init__(self, scenario: Scenario, n_envs: int, action_set: ActionSet, layout: ObservationLayout,
                 tracker: EpisodeTracker, views: VisitViews, ablate_avoidance: bool) -> None:
        if not layout_supported(layout):
            raise NotImplementedError(f"the compiled kernels write observation layout {COMPILED_LAYOUT}, not "
                                      f"version {layout.version} {layout.names}")
        _check_cache()
        E, U, T, O = n_envs, scenario.n_uav, scenario.n_targets, scenario.n_obstacles
        uav, sensing = scenario.uav, scenario.sensing
        self.scenario, self.action_set, self.n_envs, self.n_uav = scenario, action_set, E, U
        self._tracker, self._views, self._dim = tracker, views, layout.dim
        self._disp = np.zeros((E, U, 3))
        self._events = EventArrays(
            active_before=np.zeros((E, U), bool), moved=np.zeros((E, U), bool), reflex=np.zeros((E, U), bool),
            collided=np.zeros((E, U), bool), border=np.zeros((E, U), bool), visit_count=np.zeros((E, U), np.int32),
            newly_found=np.zeros((E, U, T), bool), new_targets=np.zeros((E, U), np.int64),
            all_found_now=np.zeros(E, bool), displacement=np.zeros((E, U, 3)), cell=np.zeros((E, U), np.intp),
            failed=np.zeros((E, U), bool))
        self._event_arrays = tuple(self._events)
        self._no_normals = np.zeros((0, 3))
        self._target_prob_lt1 = sensing.target_detection_prob < 1.0
        self._no_target_uniforms = np.zeros((U, T, E), np.float32)
        self._params = (np.asarray(scenario.space.size, float), uav.avoid_distance,
                        not ablate_avoidance and O > 0,
                        (uav.separation + uav.avoid_distance) ** 2 if uav.peer_reflex and U > 1 else -1.0,
                        uav.separation ** 2, uav.radar_range ** 2, scenario.space.cell_size,
                        self._target_prob_lt1, np.float32(sensing.target_detection_prob),
                        scenario.episode.time_limit_steps, scenario.episode.max_steps)
        r = scenario.reward
        ablated = 0.0 if ablate_avoidance else 1.0
        self._reward_constants = np.array([r.r0, r.r1, r.r2, r.r3 * ablated, r.r4 * ablated, r.r5, r.r6, *r.delta])
        self._log_table = _log_table(U * scenario.episode.max_steps + 1)
        self._init_observe(scenario, layout)

    def _init_observe(self, scenario: Scenario, layout: ObservationLayout) -> None:
        E, U, O = self.n_envs, self.n_uav, scenario.n_obstacles
        uav, sensing = scenario.uav, scenario.sensing
        size = np.asarray(scenario.space.size, float)
        self._obstacle_prob_lt1 = sensing.obstacle_detection_prob < 1.0
        sigmas = (sensing.position_noise_sigma, sensing.velocity_noise_sigma)
        noisy = [i for i in (0, 1) if sigmas[i] > 0]
        self._noise_shape = (len(noisy), 3, O, U, E)
        self._no_obstacle_uniforms = np.zeros((O, U, E), np.float32)
        self._no_noise = np.zeros((0, 3, O, U, E), np.float32)
        rows = [noisy.index(i) if i in noisy else -1 for i in (0, 1)]
        self._radar = (uav.radar_range, self._obstacle_prob_lt1, np.float32(sensing.obstacle_detection_prob),
                       rows[0], rows[1], np.float32(sigmas[0]), np.float32(sigmas[1]))
        self._scales = (2.0 / size, 1.0 / size, 1.0 / uav.speed, 1.0 / uav.radar_range, uav.separation,
                        1.0 / scenario.episode.time_limit_steps, scenario.space.cell_size)
        self._starts = np.array([layout.slice(name).start for name in _PARTS], np.int64)
        self._counts = (K_OBSTACLES, M_PEERS)
        self._dir_matrix = _observation_constants(scenario).dir_matrix
        self._inv_block_size = _observation_constants(scenario).inv_block_size
        self._fractions = np.zeros((E, self._dir_matrix.shape[1]), np.float32)
        self._own_world = np.repeat(np.arange(E, dtype=np.int64)[:, None], U, axis=1)  # the shared map of world e
        self._own_map = np.arange(E * U, dtype=np.int64).reshape(E, U)  # with a radio: UAV u's own map
        self._team_key: tuple[int, ...] | None = None
        self._team: tuple = ()

    def step(self, state: WorldState, actions: np.ndarray,
             rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
        """One step of every world (actions already shape-checked). Returns reward (E,U) float32,
        terminated, truncated (E,), active_before (E,U) and the number of worlds that ended."""
        displacement = self._displacement(actions)
        if not state.visits.flags.c_contiguous:
            raise ValueError("state.visits must be C-contiguous")
        n_obstacles, n_targets = motion_counts(state.obstacle_motion, state.target_motion)
        draws = (rng.standard_normal((n_obstacles, 3)) if n_obstacles else self._no_normals,
                 rng.standard_normal((n_targets, 3)) if n_targets else self._no_normals,
                 rng.random(self._no_target_uniforms.shape, dtype=np.float32) if self._target_prob_lt1
                 else self._no_target_uniforms)
        E, U = self.n_envs, self.n_uav
        reward, terminated, truncated = np.empty((E, U), np.float32), np.empty(E, bool), np.empty(E, bool)
        views = (self._views.code, self._views.slabs, self._views.blocks, self._log_table)
        ended, largest = step_worlds(_world_arrays(state), displacement, draws, self._params,
                                     self._reward_constants, self._tracker.running_sums(), views, self._event_arrays,
                                     reward, terminated, truncated)
        if largest >= self._log_table.shape[0]:  # past U * max_steps visits (no autoreset): a longer table
            self._log_table = _log_table(2 * largest + 1)
        return reward, terminated, truncated, self._events.active_before.copy(), ended

    def _displacement(self, actions: np.ndarray) -> np.ndarray:
        """(E,U,3) float64 world units per step, as :meth:`ActionSet.displacement` gives it."""
        directions = self.action_set.directions
        if directions is None or actions.dtype.kind not in "iu":
            return np.ascontiguousarray(self.action_set.displacement(actions, self.scenario.uav.speed))
        index = np.ascontiguousarray(actions, dtype=np.int64)
        if discrete_displacement(index, directions, self.scenario.uav.speed, self._disp):
            self.action_set.displacement(actions, self.scenario.uav.speed)  # raises the reference's error
            raise AssertionError("unreachable: the action set accepted an action the kernel refused")
        return self._disp

    def observe(self, state: WorldState, rng: np.random.Generator, radio: TeamRadio | None = None) -> np.ndarray:
        """Observations (E,U,D) float32 of the current state; the radar is sampled here. With a
        limited radio (``radio``) each UAV's team parts come from its own knowledge."""
        uniforms = (rng.random(self._no_obstacle_uniforms.shape, dtype=np.float32) if self._obstacle_prob_lt1
                    else self._no_obstacle_uniforms)
        noise = standard_normal_f32(rng, self._noise_shape) if self._noise_shape[0] else self._no_noise
        E, U = self.n_envs, self.n_uav
        if radio is None:
            np.matmul(self._views.slabs, self._dir_matrix, out=self._fractions)
            code, fractions, blocks = self._views.code, self._fractions, self._views.blocks
            team = self._shared_team(state)
        else:
            code, fractions, blocks = radio.views.code, radio.unvisited_fractions(self._dir_matrix), radio.views.blocks
            team = (self._own_map, radio.known_found, radio.peer_pos, radio.peer_present)
        radar = self._radar[:3] + (uniforms, noise) + self._radar[3:]
        world = (state.uav_pos, state.uav_vel, state.uav_active, state.obstacle_pos, state.obstacle_vel,
                 state.obstacle_radius)
        obs = np.empty((E, U, self._dim), np.float32)
        observe_worlds(world, team, state.step, radar, self._scales, self._starts, self._counts, code, fractions,
                       blocks, self._inv_block_size, obs)
        return obs

    def _shared_team(self, state: WorldState) -> tuple:
        """The team parts every UAV shares without a radio, as broadcast views of the state (made
        again only when the state's arrays are other objects: a broadcast costs ~10 us)."""
        key = (id(state.target_found), id(state.uav_pos), id(state.uav_active))
        if self._team_key != key:
            E, U = self.n_envs, self.n_uav
            found = state.target_found
            self._team = (self._own_world, np.broadcast_to(found[:, None, :], (E, U, found.shape[1])),
                          np.broadcast_to(state.uav_pos[:, None], (E, U, U, 3)),
                          np.broadcast_to(state.uav_active[:, None], (E, U, U)))
            self._team_key = key
        return self._team

    def events(self) -> StepEvents:
        """Copies of the last step's events (what ``step_world`` returns on the numpy path)."""
        copies = {name: getattr(self._events, name).copy() for name in EventArrays._fields}
        del copies["active_before"]
        return StepEvents(**copies)


def _log_table(n: int) -> np.ndarray:
    """log(k + 1) for k = 0..n-1, by numpy's own log (the reference's r_s of eq. 11)."""
    return np.log(np.arange(n) + 1.0)


def _check_cache() -> None:
    """The cached kernels were compiled with today's constants of sim.state and sim.visits
    (numba's disk cache only notices edits to the kernel's own file)."""
    *codes, blocks, lut = baked_constants()
    today = [MOTION_CODES[name] for name in ("bounce", "patrol", "random_walk", "evasive")]
    if codes != today or blocks != BLOCKS_PER_AXIS or not np.array_equal(lut, VISIT_CODE_LUT):
        raise RuntimeError("the cached numba kernels were compiled with other constants of sim/state.py or "
                           "sim/visits.py: delete sim/compiled/__pycache__ (or $NUMBA_CACHE_DIR) to recompile")
