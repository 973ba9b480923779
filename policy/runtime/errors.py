"""The one run-time error of a deployed policy (load-time mismatches are
:class:`policy.runtime.contract.PolicyContractError`)."""

from __future__ import annotations


class PolicyRuntimeError(RuntimeError):
    """A policy failed one decision (it raised, returned NaN or a malformed action or state).

    The agent's decision step turns it into a logged refusal and a hold (a zero-velocity
    setpoint), never a crash that leaves the vehicle flying its last setpoint.
    """
