"""Exit statuses of ``swarmsearch agent`` and the outcome that ends with its vehicle's failure.

==  =====================================================================================
0   the team found every target, or the agent was interrupted (Ctrl-C, SIGTERM)
1   any other end of the mission: its time limit, the link lost for good, ...
2   refused to start or stopped by an error (bad option, no vehicle, bus not reachable)
3   its vehicle failed (HEARTBEAT ``system_status`` MAV_STATE_EMERGENCY): it stopped commanding,
    told the team (status ``failsafe``) and left the bus, a planned end, not a crash
==  =====================================================================================
"""

from __future__ import annotations

#: Exit status of an agent whose mission ended unfinished but in order: its time limit
#: (``--max-mission-s``, the scenario's episode length), the link lost for good, ...
EXIT_MISSION_UNFINISHED = 1
#: Exit status of an agent whose vehicle failed (see the module docstring).
EXIT_VEHICLE_FAILED = 3
#: ``AgentSummary.outcome`` when the vehicle failed.
VEHICLE_FAILED_OUTCOME = "vehicle failed"
