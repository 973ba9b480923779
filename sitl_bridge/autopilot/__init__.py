"""A PX4-like simulated autopilot over MAVLink: modes, parameters, state machine, telemetry,
links, tlogs and the server process that flies N vehicles of a scenario."""
