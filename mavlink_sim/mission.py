"""Mission items as PX4 stores them, and PX4's checks of each item on upload.

An item keeps the values it was uploaded with, so a download returns what was sent. Global
coordinates are kept in degrees whatever the wire form (MISSION_ITEM floats or
MISSION_ITEM_INT 1e7 integers); non-global items keep their x/y as plain numbers.
"""

from __future__ import annotations

import math
import struct
import zlib
from dataclasses import dataclass, replace

from mavlink_sim.dialect import MAVLinkMessage, mavlink
from mavlink_sim.geo import valid_lat_lon

M = mavlink

GLOBAL_FRAMES = {
    M.MAV_FRAME_GLOBAL,
    M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    M.MAV_FRAME_GLOBAL_INT,
    M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
}
RELATIVE_FRAMES = {M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}

# Commands PX4 accepts with a position (frame global) and without one (frame MISSION).
NAV_COMMANDS = {
    M.MAV_CMD_NAV_WAYPOINT,
    M.MAV_CMD_NAV_LOITER_UNLIM,
    M.MAV_CMD_NAV_LOITER_TIME,
    M.MAV_CMD_NAV_LAND,
    M.MAV_CMD_NAV_TAKEOFF,
    M.MAV_CMD_NAV_LOITER_TO_ALT,
    M.MAV_CMD_DO_SET_ROI_LOCATION,
    M.MAV_CMD_NAV_VTOL_TAKEOFF,
    M.MAV_CMD_NAV_VTOL_LAND,
    M.MAV_CMD_CONDITION_GATE,
    M.MAV_CMD_NAV_FENCE_RETURN_POINT,
    M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
    M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
    M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
    M.MAV_CMD_NAV_RALLY_POINT,
    M.MAV_CMD_NAV_ROI,
    M.MAV_CMD_DO_SET_ROI,
}
MISSION_FRAME_COMMANDS = {
    M.MAV_CMD_DO_JUMP,
    M.MAV_CMD_NAV_ROI,
    M.MAV_CMD_DO_SET_ROI,
    M.MAV_CMD_DO_WINCH,
    M.MAV_CMD_DO_GRIPPER,
    M.MAV_CMD_DO_CHANGE_SPEED,
    M.MAV_CMD_DO_SET_HOME,
    M.MAV_CMD_DO_LAND_START,
    M.MAV_CMD_DO_TRIGGER_CONTROL,
    M.MAV_CMD_DO_DIGICAM_CONTROL,
    M.MAV_CMD_DO_MOUNT_CONFIGURE,
    M.MAV_CMD_DO_MOUNT_CONTROL,
    M.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW,
    M.MAV_CMD_SET_CAMERA_FOCUS,
    M.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE,
    M.MAV_CMD_IMAGE_START_CAPTURE,
    M.MAV_CMD_IMAGE_STOP_CAPTURE,
    M.MAV_CMD_VIDEO_START_CAPTURE,
    M.MAV_CMD_VIDEO_STOP_CAPTURE,
    M.MAV_CMD_DO_CONTROL_VIDEO,
    M.MAV_CMD_DO_SET_CAM_TRIGG_DIST,
    M.MAV_CMD_OBLIQUE_SURVEY,
    M.MAV_CMD_DO_SET_CAM_TRIGG_INTERVAL,
    M.MAV_CMD_SET_CAMERA_MODE,
    M.MAV_CMD_SET_CAMERA_SOURCE,
    M.MAV_CMD_DO_VTOL_TRANSITION,
    M.MAV_CMD_NAV_DELAY,
    M.MAV_CMD_NAV_RETURN_TO_LAUNCH,
    M.MAV_CMD_DO_SET_ROI_WPNEXT_OFFSET,
    M.MAV_CMD_DO_SET_ROI_NONE,
    M.MAV_CMD_CONDITION_DELAY,
    M.MAV_CMD_CONDITION_DISTANCE,
    M.MAV_CMD_DO_SET_ACTUATOR,
    M.MAV_CMD_DO_AUTOTUNE_ENABLE,
    M.MAV_CMD_COMPONENT_ARM_DISARM,
}
FENCE_COMMANDS = {
    M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
    M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
    M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
    M.MAV_CMD_NAV_FENCE_RETURN_POINT,
}
RALLY_COMMANDS = {M.MAV_CMD_NAV_RALLY_POINT}
# Items a position may be left out of (NaN or 0/0): they act where the vehicle is.
POSITION_OPTIONAL = {
    M.MAV_CMD_NAV_TAKEOFF,
    M.MAV_CMD_NAV_LAND,
    M.MAV_CMD_NAV_LOITER_UNLIM,
    M.MAV_CMD_NAV_LOITER_TIME,
    M.MAV_CMD_NAV_VTOL_TAKEOFF,
    M.MAV_CMD_NAV_VTOL_LAND,
}

# MAV_MISSION_RESULT values this module answers with.
ACCEPTED: int = M.MAV_MISSION_ACCEPTED
ERROR: int = M.MAV_MISSION_ERROR
INVALID_PARAM1: int = M.MAV_MISSION_INVALID_PARAM1
INVALID_PARAM2: int = M.MAV_MISSION_INVALID_PARAM2
INVALID_PARAM5_X: int = M.MAV_MISSION_INVALID_PARAM5_X
INVALID_PARAM6_Y: int = M.MAV_MISSION_INVALID_PARAM6_Y
INVALID_PARAM7: int = M.MAV_MISSION_INVALID_PARAM7
UNSUPPORTED: int = M.MAV_MISSION_UNSUPPORTED
UNSUPPORTED_FRAME: int = M.MAV_MISSION_UNSUPPORTED_FRAME

MAX_ITEMS = {
    M.MAV_MISSION_TYPE_MISSION: 2000,
    M.MAV_MISSION_TYPE_FENCE: 63,
    M.MAV_MISSION_TYPE_RALLY: 7,
}


@dataclass(frozen=True)
class MissionItem:
    """One stored item; `x`/`y` are degrees for global frames, raw numbers otherwise."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: float
    y: float
    z: float
    mission_type: int = M.MAV_MISSION_TYPE_MISSION

    @classmethod
    def from_message(cls, msg: MAVLinkMessage) -> MissionItem:
        """From a MISSION_ITEM (float coordinates) or MISSION_ITEM_INT (1e7 integers)."""
        is_int = msg.get_type() == "MISSION_ITEM_INT"
        x, y = float(msg.x), float(msg.y)
        if is_int and msg.frame in GLOBAL_FRAMES:
            x, y = x * 1e-7, y * 1e-7
        return cls(
            seq=msg.seq,
            frame=msg.frame,
            command=msg.command,
            current=msg.current,
            autocontinue=msg.autocontinue,
            param1=msg.param1,
            param2=msg.param2,
            param3=msg.param3,
            param4=msg.param4,
            x=x,
            y=y,
            z=msg.z,
            mission_type=getattr(msg, "mission_type", 0),
        )

    @property
    def is_global(self) -> bool:
        return self.frame in GLOBAL_FRAMES

    @property
    def relative_alt(self) -> bool:
        return self.frame in RELATIVE_FRAMES

    @property
    def has_position(self) -> bool:
        """True when the item names a place (not NaN, not the 0/0 'here' marker)."""
        if not self.is_global or not (math.isfinite(self.x) and math.isfinite(self.y)):
            return False
        return not (self.x == 0.0 and self.y == 0.0 and self.command in POSITION_OPTIONAL)

    def to_message(
        self,
        target: tuple[int, int],
        *,
        int_mode: bool,
        current_seq: int,
    ) -> MAVLinkMessage:
        """The wire form PX4 sends back on download (global frames in the mode's variant)."""
        current = 1 if self.seq == current_seq else 0
        frame = self.frame
        if self.is_global:
            frame = _frame_for_mode(self.relative_alt, int_mode)
        x: float = self.x
        y: float = self.y
        build = M.MAVLink_mission_item_message
        if int_mode:
            scale = 1e7 if self.is_global else 1.0
            x, y = _to_int32(self.x * scale), _to_int32(self.y * scale)
            build = M.MAVLink_mission_item_int_message
        return build(
            target[0], target[1], self.seq, frame, self.command, current, self.autocontinue,
            self.param1, self.param2, self.param3, self.param4, x, y, self.z, self.mission_type,
        )

    def with_seq(self, seq: int) -> MissionItem:
        return replace(self, seq=seq)


def _frame_for_mode(relative: bool, int_mode: bool) -> int:
    if relative:
        frame = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT if int_mode else M.MAV_FRAME_GLOBAL_RELATIVE_ALT
    else:
        frame = M.MAV_FRAME_GLOBAL_INT if int_mode else M.MAV_FRAME_GLOBAL
    return int(frame)


def _to_int32(value: float) -> int:
    if not math.isfinite(value):
        return 0
    return max(-(2**31), min(2**31 - 1, round(value)))


@dataclass(frozen=True)
class Mission:
    """A complete stored plan of one mission type; never partial."""

    items: tuple[MissionItem, ...] = ()
    current: int = 0
    crc: int = 0

    @property
    def count(self) -> int:
        return len(self.items)


def mission_crc(items: tuple[MissionItem, ...]) -> int:
    """A 32-bit id of the plan's content, like PX4's opaque mission id."""
    crc = 0
    for it in items:
        crc = zlib.crc32(
            struct.pack(
                "<BHB7d",
                it.frame & 0xFF,
                it.command & 0xFFFF,
                it.autocontinue & 0xFF,
                it.param1,
                it.param2,
                it.param3,
                it.param4,
                it.x,
                it.y,
                it.z,
            ),
            crc,
        )
    return crc


def check_item(item: MissionItem, mission_type: int, count: int) -> int:
    """MAV_MISSION_ACCEPTED, or the MAV_MISSION_RESULT PX4 answers for this item."""
    if item.frame in GLOBAL_FRAMES:
        if item.command not in NAV_COMMANDS:
            return UNSUPPORTED
    elif item.frame == M.MAV_FRAME_MISSION:
        if item.command not in MISSION_FRAME_COMMANDS:
            return UNSUPPORTED
    else:
        return UNSUPPORTED_FRAME
    if mission_type == M.MAV_MISSION_TYPE_MISSION:
        if item.command in FENCE_COMMANDS | RALLY_COMMANDS:
            return ERROR
    elif mission_type == M.MAV_MISSION_TYPE_FENCE:
        if item.command not in FENCE_COMMANDS:
            return UNSUPPORTED
    elif mission_type == M.MAV_MISSION_TYPE_RALLY and item.command not in RALLY_COMMANDS:
        return UNSUPPORTED
    if item.frame in GLOBAL_FRAMES:
        return _check_position(item)
    return _check_params(item, count)


FENCE_POLYGONS = {
    M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
}
FENCE_CIRCLES = {M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION}
MIN_POLYGON_VERTICES = 3
MAX_FENCE_RADIUS_M = 100_000.0


def _check_position(item: MissionItem) -> int:
    if item.command in FENCE_POLYGONS and not (
        math.isfinite(item.param1) and round(item.param1) >= MIN_POLYGON_VERTICES
    ):
        return ERROR  # PX4: "Fence: too few vertices"
    if item.command in FENCE_CIRCLES and not (
        math.isfinite(item.param1) and 0.0 < item.param1 <= MAX_FENCE_RADIUS_M
    ):
        return INVALID_PARAM1
    optional = item.command in POSITION_OPTIONAL
    missing = not (math.isfinite(item.x) and math.isfinite(item.y))
    if not (optional and (missing or (item.x == 0.0 and item.y == 0.0))):
        if not (math.isfinite(item.x) and -90.0 <= item.x <= 90.0):
            return INVALID_PARAM5_X
        if not (math.isfinite(item.y) and -180.0 <= item.y <= 180.0):
            return INVALID_PARAM6_Y
        if not valid_lat_lon(item.x, item.y):
            return INVALID_PARAM5_X
    bad_alt = not math.isfinite(item.z) or abs(item.z) > 10_000.0
    if bad_alt and not (optional and math.isnan(item.z)):
        return INVALID_PARAM7
    holds = item.command in (M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LOITER_TIME)
    if holds and not (math.isfinite(item.param1) and 0.0 <= item.param1 <= 86_400.0):
        return INVALID_PARAM1
    if item.command == M.MAV_CMD_NAV_WAYPOINT and not (
        math.isnan(item.param2) or 0.0 <= item.param2 <= 1_000.0
    ):
        return INVALID_PARAM2
    return ACCEPTED


def _check_params(item: MissionItem, count: int) -> int:
    if item.command == M.MAV_CMD_DO_CHANGE_SPEED:
        speed = item.param2
        if not math.isfinite(speed) or speed > 100.0 or (speed < 0.0 and speed not in (-1.0, -2.0)):
            return INVALID_PARAM2
    elif item.command == M.MAV_CMD_DO_JUMP:
        if not (math.isfinite(item.param1) and 0 <= item.param1 < count):
            return INVALID_PARAM1
        if not (math.isfinite(item.param2) and item.param2 >= -1.0):
            return INVALID_PARAM2
    elif item.command == M.MAV_CMD_NAV_DELAY and not (
        math.isfinite(item.param1) and item.param1 >= -1.0
    ):
        return INVALID_PARAM1
    return ACCEPTED
