"""A planned vehicle failure (scenario ``[attrition]``, issue 12): the motors stop for good.

What the simulated autopilot does from the moment :meth:`Autopilot.fail` is called (the
server calls it at the scenario's seeded time, :mod:`sitl_bridge.sitl.failures`):

- the motors stop: every tick's guidance is motors-off (:func:`failed_guidance`), so the
  vehicle falls where it is (gravity, horizontal drag: :class:`sim.vehicle.MulticopterBatch`),
  lands at the foot of its fall and never moves again; on the ground it disarms ("Disarmed:
  vehicle failure"), once;
- one STATUSTEXT at severity EMERGENCY says so (:data:`FAILURE_TEXT`);
- HEARTBEAT ``system_status`` is MAV_STATE_EMERGENCY from then on (MAVLink: "lost control over
  parts or over the whole airframe; in mayday and going down"), also after the landing;
- it refuses to be flown again: every COMMAND_LONG / COMMAND_INT but the telemetry requests
  (:data:`SERVED_WHILE_FAILED`) is acknowledged MAV_RESULT_FAILED (MAVLink: "valid, but
  execution has failed ... any non-temporary problem"), setpoints and SET_MODE are ignored
  (counted in the handler's ``ignored`` under ``vehicle_failed``), it neither arms nor reboots
  (a reboot would put it back at its start, a repaired vehicle the scenario does not have).

How the firmwares report it, and where this simulator departs from them:

- PX4: ``src/modules/mavlink/streams/HEARTBEAT.hpp`` sets ``system_status`` to
  MAV_STATE_EMERGENCY for ``NAVIGATION_STATE_AUTO_LANDENGFAIL`` (the engine-failure mode) and
  to MAV_STATE_FLIGHT_TERMINATION for ``NAVIGATION_STATE_TERMINATION`` / lockdown; the
  engine-failure mode announces itself at emergency severity ("Engine failure. Loitering
  down", ``mavlink_log_emergency`` in ``src/modules/navigator/enginefailure.cpp``). The
  commander's failure detector turns a critical failure into flight termination (motors off,
  ``src/modules/commander/failsafe/failsafe.cpp``, ``fd_critical_failure`` ->
  ``Action::Terminate``), and "Terminate never clears" (``FailsafeBase::getSelectedAction``,
  ``src/modules/commander/failsafe/framework.cpp``). A motor failure can be injected with
  MAV_CMD_INJECT_FAILURE (``src/modules/commander/failure_detector/FailureInjector.cpp``).
  Here: the motors stop as in termination, and the heartbeat says EMERGENCY, the engine-failure
  state, rather than FLIGHT_TERMINATION (one state for both personalities to watch).
- ArduCopter: ``GCS_MAVLINK_Copter::vehicle_system_status`` (``ArduCopter/GCS_Mavlink.cpp``)
  reports only CRITICAL (a failsafe), STANDBY (landed) or ACTIVE; a loss of thrust or a crash is
  said at emergency severity ("Potential Thrust Loss (%d)", "Crash: Disarming",
  ``ArduCopter/crash_check.cpp``, which disarms). Here the ArduCopter personality reports
  MAV_STATE_EMERGENCY too (a departure from ArduCopter, which has no heartbeat state for a lost
  vehicle), so an agent knows the same way with either firmware.

The mode announced in the heartbeat stays what it was; the text does not start with "Crash"
or "Failsafe", so the swarm report does not count it as a collision or a failsafe.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as mavlink

from sitl_bridge.autopilot.kinematics import Guidance

#: The one STATUSTEXT of a failure (severity :data:`FAILURE_SEVERITY`); the report's tlog reader
#: recognises it by this prefix.
FAILURE_TEXT = "Vehicle failure: motors stopped"
FAILURE_SEVERITY = mavlink.MAV_SEVERITY_EMERGENCY
#: COMMAND_ACK result of every command a failed vehicle refuses.
REFUSED_RESULT = mavlink.MAV_RESULT_FAILED
#: Commands a failed vehicle still serves: they only ask for telemetry.
SERVED_WHILE_FAILED = frozenset({
    mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, mavlink.MAV_CMD_REQUEST_MESSAGE,
    mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
})

_NAN3 = (math.nan, math.nan, math.nan)


def failed_guidance() -> Guidance:
    """Motors off: no target, no speed, the vehicle falls (or rests on the ground)."""
    return Guidance(_NAN3, (0.0, 0.0, 0.0), math.nan, math.nan, 0.0, 0.0, 0.0, False)
