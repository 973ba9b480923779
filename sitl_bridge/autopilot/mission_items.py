"""Mission, fence and rally items as the vehicle stores them, and PX4's check of each item.

An item is kept as it arrived in MISSION_ITEM_INT terms (``x``/``y`` integers, degE7 in the
global frames), so a download returns what was uploaded. A legacy MISSION_ITEM (float
degrees) is converted on receipt.

:func:`check_item` answers as PX4's ``MavlinkMissionManager::parse_mavlink_mission_item``
(``src/modules/mavlink/mavlink_mission.cpp``): a global frame with a navigation command PX4
parses, or MAV_FRAME_MISSION with a command PX4 stores; anything else is
MAV_MISSION_UNSUPPORTED (command) or MAV_MISSION_UNSUPPORTED_FRAME (frame). PX4 then refuses
mission items that belong to fences or rally points and fence polygons of fewer than 3
vertices (``handle_mission_item_both``: MAV_MISSION_ERROR). Beyond PX4 (which leaves this
to its mission feasibility check, at start), a latitude outside [-90, 90], a longitude
outside [-180, 180] or a non-finite altitude is refused at upload with the MAVLink codes
MAV_MISSION_INVALID_PARAM5_X / _PARAM6_Y / _PARAM7, and a fence circle whose radius is not above
0 with MAV_MISSION_INVALID_PARAM1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

MISSION = mavlink.MAV_MISSION_TYPE_MISSION
FENCE = mavlink.MAV_MISSION_TYPE_FENCE
RALLY = mavlink.MAV_MISSION_TYPE_RALLY

GLOBAL_FRAMES = frozenset({mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                           mavlink.MAV_FRAME_GLOBAL_INT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT})
RELATIVE_ALT_FRAMES = frozenset({mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT})

FENCE_POLYGON = frozenset({mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                           mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION})
FENCE_CIRCLE = frozenset({mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION})
FENCE_COMMANDS = FENCE_POLYGON | FENCE_CIRCLE | {mavlink.MAV_CMD_NAV_FENCE_RETURN_POINT}

#: Commands with coordinates PX4 parses (``parse_mavlink_mission_item``, global frames).
GLOBAL_COMMANDS = frozenset({
    mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_CMD_NAV_LOITER_UNLIM, mavlink.MAV_CMD_NAV_LOITER_TIME,
    mavlink.MAV_CMD_NAV_LAND, mavlink.MAV_CMD_NAV_TAKEOFF, mavlink.MAV_CMD_NAV_LOITER_TO_ALT,
    mavlink.MAV_CMD_DO_SET_ROI_LOCATION, mavlink.MAV_CMD_NAV_VTOL_TAKEOFF, mavlink.MAV_CMD_NAV_VTOL_LAND,
    mavlink.MAV_CMD_CONDITION_GATE, mavlink.MAV_CMD_NAV_RALLY_POINT, *FENCE_COMMANDS,
})
#: Commands without coordinates PX4 stores (MAV_FRAME_MISSION).
MISSION_FRAME_COMMANDS = frozenset({
    mavlink.MAV_CMD_DO_JUMP, mavlink.MAV_CMD_DO_CHANGE_SPEED, mavlink.MAV_CMD_DO_SET_HOME,
    mavlink.MAV_CMD_DO_LAND_START, mavlink.MAV_CMD_DO_TRIGGER_CONTROL, mavlink.MAV_CMD_DO_DIGICAM_CONTROL,
    mavlink.MAV_CMD_DO_MOUNT_CONFIGURE, mavlink.MAV_CMD_DO_MOUNT_CONTROL,
    mavlink.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, mavlink.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE,
    mavlink.MAV_CMD_IMAGE_START_CAPTURE, mavlink.MAV_CMD_IMAGE_STOP_CAPTURE, mavlink.MAV_CMD_VIDEO_START_CAPTURE,
    mavlink.MAV_CMD_VIDEO_STOP_CAPTURE, mavlink.MAV_CMD_DO_CONTROL_VIDEO, mavlink.MAV_CMD_DO_SET_CAM_TRIGG_DIST,
    mavlink.MAV_CMD_OBLIQUE_SURVEY, mavlink.MAV_CMD_DO_SET_CAM_TRIGG_INTERVAL, mavlink.MAV_CMD_SET_CAMERA_MODE,
    mavlink.MAV_CMD_DO_VTOL_TRANSITION, mavlink.MAV_CMD_NAV_DELAY, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH,
    mavlink.MAV_CMD_DO_SET_ROI_WPNEXT_OFFSET, mavlink.MAV_CMD_DO_SET_ROI_NONE, mavlink.MAV_CMD_CONDITION_DELAY,
    mavlink.MAV_CMD_CONDITION_DISTANCE, mavlink.MAV_CMD_DO_SET_ACTUATOR, mavlink.MAV_CMD_DO_WINCH,
    mavlink.MAV_CMD_DO_GRIPPER,
})


@dataclass(frozen=True)
class MissionItem:
    """One stored item: MISSION_ITEM_INT fields. ``x``/``y`` are degE7 in global frames
    (plain integers in MAV_FRAME_MISSION); ``z`` metres (AMSL, or above home in the relative
    frames)."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    params: tuple[float, float, float, float]
    x: int
    y: int
    z: float
    mission_type: int

    @property
    def lat_deg(self) -> float:
        return self.x * 1e-7

    @property
    def lon_deg(self) -> float:
        return self.y * 1e-7

    def to_int_message(self, target: tuple[int, int], current_seq: int) -> mavlink.MAVLink_message:
        """MISSION_ITEM_INT for ``target`` (sysid, compid); ``current`` marks ``current_seq``."""
        p1, p2, p3, p4 = self.params
        return mavlink.MAVLink_mission_item_int_message(
            target[0], target[1], self.seq, self.frame, self.command, int(self.seq == current_seq),
            self.autocontinue, p1, p2, p3, p4, self.x, self.y, self.z, self.mission_type)

    def to_float_message(self, target: tuple[int, int], current_seq: int) -> mavlink.MAVLink_message:
        """MISSION_ITEM (float degrees) for a client that asked with MISSION_REQUEST."""
        p1, p2, p3, p4 = self.params
        x, y = (self.lat_deg, self.lon_deg) if self.frame in GLOBAL_FRAMES else (float(self.x), float(self.y))
        frame = {mavlink.MAV_FRAME_GLOBAL_INT: mavlink.MAV_FRAME_GLOBAL,
                 mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT}.get(self.frame,
                                                                                               self.frame)
        return mavlink.MAVLink_mission_item_message(
            target[0], target[1], self.seq, frame, self.command, int(self.seq == current_seq),
            self.autocontinue, p1, p2, p3, p4, x, y, self.z, self.mission_type)


def item_from_message(msg: mavlink.MAVLink_message) -> MissionItem:
    """The stored form of a MISSION_ITEM_INT or MISSION_ITEM (float degrees -> degE7).
    Raises ValueError for float coordinates that are not finite."""
    x, y = msg.x, msg.y
    if msg.get_type() == "MISSION_ITEM":
        if not (math.isfinite(x) and math.isfinite(y)):
            raise ValueError("MISSION_ITEM x/y not finite")
        scale = 1e7 if msg.frame in GLOBAL_FRAMES else 1.0
        x, y = round(x * scale), round(y * scale)
    return MissionItem(msg.seq, msg.frame, msg.command, msg.current, msg.autocontinue,
                       (msg.param1, msg.param2, msg.param3, msg.param4), int(x), int(y), msg.z, msg.mission_type)


def check_item(item: MissionItem) -> int:
    """MAV_MISSION_RESULT for storing ``item`` in its list (module docstring)."""
    if item.frame in GLOBAL_FRAMES:
        if item.command not in GLOBAL_COMMANDS:
            return mavlink.MAV_MISSION_UNSUPPORTED
        if not -90.0 <= item.lat_deg <= 90.0:
            return mavlink.MAV_MISSION_INVALID_PARAM5_X
        if not -180.0 <= item.lon_deg <= 180.0:
            return mavlink.MAV_MISSION_INVALID_PARAM6_Y
        if not math.isfinite(item.z):
            return mavlink.MAV_MISSION_INVALID_PARAM7
    elif item.frame == mavlink.MAV_FRAME_MISSION:
        if item.command not in MISSION_FRAME_COMMANDS:
            return mavlink.MAV_MISSION_UNSUPPORTED
    else:
        return mavlink.MAV_MISSION_UNSUPPORTED_FRAME
    if item.mission_type == MISSION and (item.command in FENCE_COMMANDS
                                         or item.command == mavlink.MAV_CMD_NAV_RALLY_POINT):
        return mavlink.MAV_MISSION_ERROR
    if item.mission_type == FENCE:
        if item.command in FENCE_POLYGON and round(item.params[0]) < 3:
            return mavlink.MAV_MISSION_ERROR
        if item.command in FENCE_CIRCLE and not (math.isfinite(item.params[0]) and item.params[0] > 0):
            return mavlink.MAV_MISSION_INVALID_PARAM1
    return mavlink.MAV_MISSION_ACCEPTED
