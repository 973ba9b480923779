"""Fuzzing the MAVLink ports of the simulated autopilot and of an agent link (``swarmsearch fuzz``)."""
