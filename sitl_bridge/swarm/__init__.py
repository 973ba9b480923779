"""``swarmsearch swarm``: one command that flies a whole simulated swarm and reports on it.

Modules: :mod:`.ports` (free ports), :mod:`.processes` (child processes in their own process
groups), :mod:`.watch` (world truth and team messages from zenoh), :mod:`.progress` (live
status lines), :mod:`.report` (the mission report from the simulator's truth), :mod:`.plots`
(trajectory pictures), :mod:`.tlogs` (what the tlogs say), :mod:`.argv` (the ``sitl`` and
``agent`` argument lists of child processes), :mod:`.launcher` (all of it).
"""
