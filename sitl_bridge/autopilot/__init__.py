"""One simulated vehicle's firmware logic, PX4-like: the commander's state machine
(:mod:`.autopilot`), what each flight mode flies (:mod:`.flight_logic`), missions (the transfer
protocol in :mod:`.mission_protocol`, items in :mod:`.mission_items`, AUTO.MISSION in
:mod:`.mission_flight`), the uploaded geofence (:mod:`.geofence`), parameters, offboard
setpoints, MAVLink message and command handlers, telemetry encoders and stream rates.
No sockets and no world: the server in :mod:`sitl_bridge.sitl` owns both.

To handle a new MAV_CMD, add a row to ``commands.HANDLERS``; a new message, an entry in
``handler.VehicleHandler``'s dispatch table; a new mission item, its command in
``mission_items`` (what is stored) and ``mission_flight`` (what is flown); and a row in the
README's MAVLink conformance table."""
