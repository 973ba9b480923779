"""The scripted baselines flown by one deployed UAV: ``--policy bayes-search`` / ``greedy-frontier``.

The simulator's baselines (:mod:`policy.baselines`) drive a whole team from the env's state. A
deployed agent knows only what it senses and hears, so :class:`KnownTeamWorld` writes that into
the state of a one-world :class:`sim.env.SearchEnv` (numpy backend, never stepped) each decision
step, all in world units:

- its own position and last displacement (telemetry: NED m and m/s -> world units, per step);
- each live peer at the position of its last accepted team message, as sent (not
  extrapolated), active; a peer it has not heard (never, stale, or its token gone) inactive:
  the baseline plans for the team it knows of;
- obstacles: the tracker's estimates (centre, velocity, radius) predicted to decision time;
- the team visit grid: the agent's own team map (its own visits and the explored cells it
  received: what the radio carried);
- the step count since the mission started.

The baseline then runs unchanged for the whole known team (its deconfliction, in UAV index
order, works from this UAV's picture of its peers) and the agent flies its own row, through the
decision path of a trained policy (:class:`~sitl_bridge.agent.decision.DecisionMaker`: it calls
:meth:`TeamBaselinePolicy.see_team` then ``act`` inside the guard and the time budget, then the
safety layer). Torch-free: numpy, the simulator and the baselines only.

``bayes-search``'s target-probability map takes the own radar sweep every step and a peer's
sweep for each of its team messages merged in that step, at the position the message names
(:class:`HeardBayesSearch` answers :meth:`policy.baselines.bayes_search.BayesSearch.sweeps_heard`,
the baseline's hook for this): with the scenario's limited radio
(:mod:`sitl_bridge.agent.radio`) the map sees only the sweeps that were heard, late ones late.
Cells the team map gains that no sweep of the step explains (none of the swept UAVs is in
them: the visits of a lost message repaired by a later one, a peer's full map merged after a
partition) count as one sweep each from the cell's centre, in the step they arrive
(:meth:`KnownTeamWorld.unexplained_cells`): the ground the other side of a partition searched is
not searched again. The map has predicted the targets' motion since those sweeps happened, so
it takes them as fresher than they are: a late sweep removes mass the targets may have carried
back in.

Where this differs from ``swarmsearch eval``: the peers' goals are not on the wire, so each
UAV's deconfliction works from its own picture of them (the team's plan when every map is the
same; an estimate otherwise); ``bayes-search`` leaves out removing the ground around sensed
static obstacles from its prior (the simulator does it per obstacle slot; tracks have no fixed
slots and their radii are estimates); the steering's detour runs as in the simulator, and the
agent's safety layer still has the last word.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from policy.baselines.base import Controller
from policy.baselines.bayes_search import BayesSearch
from policy.baselines.greedy_frontier import GreedyFrontier
from sim.env import SearchEnv
from sim.geo import ned_m_to_world
from sim.scenario import Scenario
from sim.world import cell_index
from sitl_bridge.agent.config import AGENT_BASELINES
from sitl_bridge.agent.decision import DecisionInputs
from sitl_bridge.agent.sweep_policy import SWEEP_PATTERN_OF, SWEEP_POLICY_NAMES, LaneSweepPolicy

#: The ``--policy`` names flown from the agent's team picture (the lawnmower reads only its own
#: position: :mod:`sitl_bridge.agent.sweep_policy`).
TEAM_BASELINE_NAMES = ("bayes-search", "greedy-frontier")


class HeardBayesSearch(BayesSearch):
    """:class:`BayesSearch` whose map takes the sweeps the agent heard (module docstring)."""

    def __init__(self) -> None:
        super().__init__()
        self.heard: np.ndarray | None = None
        #: (1, K, 3) world units: centres of the team-map cells no heard sweep explains, swept
        #: once at the next map update (:meth:`KnownTeamWorld.unexplained_cells`)
        self.late_sweeps = np.zeros((1, 0, 3))

    def sweeps_heard(self, env: SearchEnv) -> np.ndarray:
        """(1,U) bool: the own sweep and the peers whose team message was merged this step."""
        return self.heard if self.heard is not None else np.zeros((env.n_envs, env.n_uav), bool)

    def _update_map(self, env: SearchEnv, fresh: np.ndarray) -> None:
        """The baseline's update, then the late sweeps (negative information at each centre)."""
        super()._update_map(env, fresh)
        if self.late_sweeps.shape[1]:
            self.belief.observe(self.late_sweeps, np.ones(self.late_sweeps.shape[:2], bool))
            self.late_sweeps = np.zeros((1, 0, 3))

    def _exclude_static_obstacles(self, env: SearchEnv, fresh: np.ndarray) -> None:
        """Left out in deployment (module docstring)."""


class KnownTeamWorld:
    """One world of ``scenario`` holding what UAV ``uav`` knows (module docstring): ``env``
    is the :class:`SearchEnv` the baselines read, ``update`` refreshes its state."""

    def __init__(self, scenario: Scenario, uav: int) -> None:
        if not 0 <= uav < scenario.n_uav:
            raise ValueError(f"uav {uav} is not a UAV of scenario '{scenario.name}' (0..{scenario.n_uav - 1})")
        self.scenario, self.uav = scenario, uav
        self.env = SearchEnv(scenario, n_envs=1, seed=0, autoreset=False, backend="numpy")
        st = self.env.state
        st.uav_pos[0] = np.asarray(scenario.uav.starts, float)
        st.uav_vel[...] = 0.0
        st.uav_active[...] = False
        st.uav_failed[...] = False
        st.step[...] = 0
        self._mpu, self._step_s = scenario.space.meters_per_unit, scenario.space.step_s
        self._explored = np.zeros(scenario.space.grid_shape, bool)  # the team map's cells at the last call

    def _world(self, ned: np.ndarray) -> np.ndarray:
        return ned_m_to_world(np.asarray(ned, float).reshape(-1, 3), self._mpu)

    def update(self, inp: DecisionInputs) -> np.ndarray:
        """Write ``inp`` into the state; returns (1,U) bool, the sweeps heard this step (own
        always; peers with a message merged this step)."""
        st = self.env.state
        U = self.env.n_uav
        swept = np.zeros((1, U), bool)
        active = np.zeros(U, bool)
        st.uav_pos[0, self.uav] = self._world(inp.pos_ned_m)[0]
        st.uav_vel[0, self.uav] = self._world(inp.vel_ned_m_s)[0] * self._step_s
        active[self.uav] = swept[0, self.uav] = True
        if inp.heard is not None:
            for peer, pos in inp.heard.pos_ned_m.items():
                if 0 <= peer < U and peer != self.uav:
                    st.uav_pos[0, peer] = self._world(pos)[0]
                    st.uav_vel[0, peer] = self._world(inp.heard.vel_ned_m_s[peer])[0] * self._step_s
                    active[peer] = True
                    swept[0, peer] = peer in inp.heard.swept
        st.uav_active[0] = active
        st.step[0] = inp.step
        st.visits[0] = inp.visits
        n = len(inp.obstacles)
        pos = self._world(np.array([o.pos_ned_m for o in inp.obstacles]).reshape(n, 3))
        vel = self._world(np.array([o.vel_ned_m_s for o in inp.obstacles]).reshape(n, 3)) * self._step_s
        radius = np.array([o.radius_m / self._mpu for o in inp.obstacles], float).reshape(1, n)
        self.env.state = dataclasses.replace(st, obstacle_pos=pos[None], obstacle_vel=vel[None],
                                             obstacle_radius=radius)
        return swept

    def unexplained_cells(self, visits: np.ndarray, swept: np.ndarray) -> np.ndarray:
        """(1, K, 3) world units: the centres of the cells the team map ``visits`` (gx, gy, gz)
        explores that it did not at the last call and that hold none of the UAVs whose sweep
        ``swept`` (1, U) reaches the map this step (call after :meth:`update`)."""
        explored = np.asarray(visits) > 0
        new = explored & ~self._explored
        self._explored = explored
        space = self.scenario.space
        for ix, iy, iz in cell_index(self.env.state.uav_pos[0, np.flatnonzero(swept[0])], space.cell_size,
                                     space.grid_shape):
            new[ix, iy, iz] = False
        return ((np.argwhere(new) + 0.5) * space.cell_size)[None]


class TeamBaselinePolicy:
    """A simulator baseline ``controller`` flown by UAV ``uav`` from its team picture; an
    ordinary agent :data:`~sitl_bridge.agent.decision.Policy` (``act(obs, greedy, rng,
    agent_index)``) with the ``see_team`` hook of :class:`~sitl_bridge.agent.decision.DecisionMaker`."""

    def __init__(self, scenario: Scenario, uav: int, controller: Controller, name: str) -> None:
        self.scenario, self.uav, self.name = scenario, uav, name
        self.world = KnownTeamWorld(scenario, uav)
        self.controller = controller
        controller.reset(self.world.env)  # the set-up (maps, footprints: up to a second) before the first decision
        self._seen = False

    def see_team(self, inp: DecisionInputs) -> None:
        """This step's knowledge (called by the decision maker just before :meth:`act`)."""
        swept = self.world.update(inp)
        if isinstance(self.controller, HeardBayesSearch):  # the only baseline with a map of sweeps
            self.controller.heard = swept
            self.controller.late_sweeps = self.world.unexplained_cells(inp.visits, swept)
        self._seen = True

    def act(self, obs: np.ndarray, greedy: bool = True, rng: np.random.Generator | None = None,
            agent_index: int | None = None) -> np.ndarray:
        """The own UAV's action (an index of the scenario's action set, or a (3,) velocity in world
        units per step) from the controller run over the known team; ``obs`` is not read (the
        team picture is), ``greedy`` and ``rng`` are ignored (deterministic)."""
        del obs, greedy, rng, agent_index
        if not self._seen:
            raise RuntimeError(f"{self.name}: act() before see_team(): fly it through the agent's DecisionMaker")
        self._seen = False
        actions = np.asarray(self.controller.act(self.world.env, np.zeros(0, np.float32)))
        own = actions[0, self.uav]
        return own.astype(np.int64) if self.world.env.action_set.is_discrete else own.astype(np.float32)


def is_agent_baseline(name: str | None) -> bool:
    """Whether ``--policy name`` names a scripted baseline (no policy file)."""
    return name in AGENT_BASELINES


def make_agent_baseline(name: str, scenario: Scenario, uav: int) -> TeamBaselinePolicy | LaneSweepPolicy:
    """The baseline ``name`` (:data:`~sitl_bridge.agent.config.AGENT_BASELINES`) flown by UAV ``uav``."""
    if name in SWEEP_POLICY_NAMES:
        return LaneSweepPolicy(scenario, uav, pattern=SWEEP_PATTERN_OF[name])
    return make_team_baseline(name, scenario, uav)


def make_team_baseline(name: str, scenario: Scenario, uav: int) -> TeamBaselinePolicy:
    """``bayes-search`` or ``greedy-frontier`` for UAV ``uav`` (ValueError naming the choices)."""
    controllers = {"bayes-search": HeardBayesSearch, "greedy-frontier": GreedyFrontier}
    if name not in controllers:
        raise ValueError(f"unknown team baseline {name!r}: choose one of {', '.join(TEAM_BASELINE_NAMES)}")
    return TeamBaselinePolicy(scenario, uav, controllers[name](), name)
