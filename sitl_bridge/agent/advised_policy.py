"""The policy one agent flies, from its ``--policy``: a scripted baseline, or a learned policy with
its advisor beside it when its contract names one (:mod:`policy.advice`).

A policy trained with an advisor reads the observation followed by the advisor's action for the
same UAV at the same step. In the agent that advisor is the baseline this UAV flies on its own
(:func:`sitl_bridge.agent.baseline_policy.make_agent_baseline`: the lawnmower from its own
position and tracks, the team baselines from its team picture), so it knows only what the UAV
sensed and heard, as the learned policy does. :class:`AdvisedPolicy` steps the advisor once per
decision, inside the decision maker's guard and time budget, and passes on the team hooks the
advisor answers (``see_team`` before each decision, ``plan_over`` after a loss). The advisor's
plan lives as long as the process, as the learned policy's recurrent state does: a restarted
agent plans again from its own strip's start, as the baseline itself does.
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np

from policy.advice import advised
from policy.runtime.contract import DeployablePolicy, PolicyContract
from sim.actions import action_set_for
from sim.scenario import Scenario
from sitl_bridge.agent.baseline_policy import is_agent_baseline, make_agent_baseline
from sitl_bridge.agent.decision import DecisionInputs

log = logging.getLogger(__name__)


class AdvisedPolicy:
    """``learned`` (a :class:`DeployablePolicy` whose contract names an advisor) with ``advisor``
    (an agent baseline for the same UAV) beside it; a :class:`DeployablePolicy` itself."""

    def __init__(self, learned: DeployablePolicy, advisor: Any, scenario: Scenario) -> None:
        self.learned = learned
        self.advisor = advisor
        self.contract: PolicyContract = learned.contract
        self._n_actions = action_set_for(scenario.uav.action_set).n
        self._speed = float(scenario.uav.speed)

    def initial_state(self) -> np.ndarray:
        return self.learned.initial_state()

    def see_team(self, inp: DecisionInputs) -> None:
        """The step's team knowledge, for an advisor that plans from it (the team baselines)."""
        see_team = getattr(self.advisor, "see_team", None)
        if callable(see_team):
            see_team(inp)

    def plan_over(self, members: np.ndarray, positions_world: np.ndarray, step: int) -> None:
        """The team after a loss, for an advisor that plans its lanes over it (the lawnmower)."""
        plan_over = getattr(self.advisor, "plan_over", None)
        if callable(plan_over):
            plan_over(members, positions_world, step)

    def advice(self, obs: np.ndarray, agent_index: int) -> np.ndarray:
        """The advisor's action for ``obs`` (D,) (an index, or a (3,) velocity in world units per step)."""
        return np.asarray(self.advisor.act(obs, greedy=True, rng=None, agent_index=agent_index))

    def act(self, obs: np.ndarray, state: np.ndarray, *, agent_index: int, greedy: bool = True,
            rng: np.random.Generator | None = None) -> tuple[Any, np.ndarray]:
        """obs (D,) the layout's observation -> the learned policy's (action, next state), fed
        the observation with the advisor's action appended."""
        full = advised(obs, self.advice(obs, agent_index), self._n_actions, self._speed)
        return self.learned.act(full, state, agent_index=agent_index, greedy=greedy, rng=rng)


def load_agent_policy(spec: str | None, scenario: Scenario, uav: int,
                      contract_fields: dict[str, str] | None = None) -> Any:
    """What UAV ``uav`` flies for ``--policy spec``: a scripted baseline flown through the
    decision path, or the loaded policy (checked against ``scenario``,
    :func:`policy.runtime.loading.load_deployable_policy`; None: the scenario's shipped policy)
    with its advisor beside it when its contract names one. ValueError for a bad policy."""
    from policy.runtime.loading import load_deployable_policy

    if is_agent_baseline(spec):
        if contract_fields:
            raise ValueError(f"--policy-meta applies to .onnx models only, not to --policy {spec}")
        return make_agent_baseline(str(spec), scenario, uav)
    policy = load_deployable_policy(spec or scenario.name, scenario, dict(contract_fields or {}))
    advisor = policy.contract.advisor
    if advisor is None:
        return policy
    log.info("uav %d: %s flies with its advisor %s beside it", uav, spec or scenario.name, advisor)
    return AdvisedPolicy(policy, make_agent_baseline(advisor, scenario, uav), scenario)
