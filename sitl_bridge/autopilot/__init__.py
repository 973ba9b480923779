"""One simulated vehicle's firmware logic, PX4-like: the commander's state machine
(:mod:`.autopilot`), what each flight mode flies (:mod:`.flight_logic`), parameters, offboard
setpoints, MAVLink message and command handlers, telemetry encoders and stream rates.
No sockets and no world: the server in :mod:`sitl_bridge.sitl` owns both."""
