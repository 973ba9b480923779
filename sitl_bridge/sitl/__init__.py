"""The simulated-autopilot server: the fleet of vehicles, the world truth and radar publishers,
the telemetry scheduler, the pacing clock and the UDP sockets (``swarmsearch sitl``)."""
