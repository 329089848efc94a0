"""The command boundary: a decoded COMMAND_LONG / COMMAND_INT, and which values each
command's parameters may take (sans-IO, pure).

Every command the stub handles is checked here before any state is touched. A parameter
outside its bound gets MAV_RESULT_DENIED, as PX4 answers a malformed request, and the vehicle
is unchanged. Bounds are what a vehicle can act on and the wire can carry back: positions on
the globe, altitudes within +-10 km (the mission items' limit), message ids MESSAGE_INTERVAL
can name, whole numbers where a count or id is meant. NaN is MAVLink's "unused" and is
allowed unless a value is required; +-inf never is. Finer, state-dependent checks (a speed
of -1 means "default", a capture interval below the camera's minimum...) stay with each
handler; this table only keeps impossible values out.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from mavlink_sim.dialect import MAVLinkMessage, mavlink
from mavlink_sim.mission import GLOBAL_FRAMES

M = mavlink
MAX_ALTITUDE_M = 10_000.0
MIN_ALTITUDE_M = -500.0
MAX_YAW_RAD = 4 * math.pi
MAX_SPEED_M_S = 100.0
MAX_MESSAGE_ID = 2**24 - 1  # MAVLink 2 message ids are 24 bits
MAX_STREAM_ID = 2**16 - 1  # MESSAGE_INTERVAL.message_id is a uint16
MAX_INTERVAL_US = 1e9
MAX_IMAGES = 1_000_000
MAX_TRIGGER_DISTANCE_M = 10_000.0
MAX_SEQ = 2**16 - 1
INT32_UNKNOWN = 0x7FFFFFFF  # COMMAND_INT's x/y "not given"


@dataclass(frozen=True)
class Command:
    """A decoded COMMAND_LONG or COMMAND_INT (positions in degrees, frame None for LONG)."""

    command: int
    params: tuple[float, float, float, float, float, float, float]
    frame: int | None
    target_system: int
    target_component: int
    sender: tuple[int, int]

    @classmethod
    def from_message(cls, msg: MAVLinkMessage, sender: tuple[int, int]) -> Command:
        if msg.get_type() == "COMMAND_INT":
            x, y = float(msg.x), float(msg.y)
            if msg.frame in GLOBAL_FRAMES:
                x = math.nan if msg.x == INT32_UNKNOWN else x * 1e-7
                y = math.nan if msg.y == INT32_UNKNOWN else y * 1e-7
            params = (msg.param1, msg.param2, msg.param3, msg.param4, x, y, msg.z)
            return cls(
                msg.command, params, msg.frame, msg.target_system, msg.target_component, sender
            )
        params = (
            msg.param1,
            msg.param2,
            msg.param3,
            msg.param4,
            msg.param5,
            msg.param6,
            msg.param7,
        )
        return cls(msg.command, params, None, msg.target_system, msg.target_component, sender)

    def p(self, index: int) -> float:
        """Parameter `index` (1-based, like the MAVLink spec)."""
        return float(self.params[index - 1])


def int_or_none(value: float) -> int | None:
    """A command parameter that encodes an integer, or None when it cannot be one."""
    if not math.isfinite(value) or abs(value) > 2**31:
        return None
    return round(value)


@dataclass(frozen=True)
class Bound:
    """A parameter's accepted range; `nan_ok` when NaN means "unused / keep"."""

    name: str
    low: float
    high: float
    nan_ok: bool = True
    whole: bool = False

    def refuses(self, value: float) -> bool:
        if math.isnan(value):
            return not self.nan_ok
        if not self.low <= value <= self.high:
            return True
        return self.whole and value != math.floor(value)


LAT = Bound("latitude", -90.0, 90.0)
LON = Bound("longitude", -180.0, 180.0)
ALT = Bound("altitude", MIN_ALTITUDE_M, MAX_ALTITUDE_M)
YAW_RAD = Bound("yaw", -MAX_YAW_RAD, MAX_YAW_RAD)
UNIT = Bound("flag", -1.0, 1.0)
GIMBAL_DEVICE = Bound("gimbal device id", 0, 255, whole=True)
CONTROL_ID = Bound("system/component id", -3, 255, whole=True)
POSITION = {5: LAT, 6: LON, 7: ALT}

# Parameter bounds (1-based index) of every command the stub handles.
RULES: dict[int, dict[int, Bound]] = {
    M.MAV_CMD_NAV_TAKEOFF: {4: YAW_RAD, **POSITION},
    M.MAV_CMD_NAV_LAND: {4: YAW_RAD, **POSITION},
    M.MAV_CMD_DO_REPOSITION: {
        1: Bound("ground speed", -1.0, MAX_SPEED_M_S),
        2: Bound("flags", 0, 2**31 - 1, whole=True),
        4: YAW_RAD,
        **POSITION,
    },
    M.MAV_CMD_DO_CHANGE_SPEED: {
        1: Bound("speed type", 0, 3, whole=True),
        2: Bound("speed", -2.0, MAX_SPEED_M_S),
        3: Bound("throttle", -2.0, 100.0),
    },
    M.MAV_CMD_MISSION_START: {
        1: Bound("first item", -1, MAX_SEQ, whole=True),
        2: Bound("last item", -1, MAX_SEQ, whole=True),
    },
    M.MAV_CMD_DO_SET_MISSION_CURRENT: {1: Bound("item", -1, MAX_SEQ, nan_ok=False, whole=True)},
    M.MAV_CMD_DO_SET_HOME: {1: Bound("use current", 0.0, 1.0), **POSITION},
    M.MAV_CMD_REQUEST_MESSAGE: {
        1: Bound("message id", 0, MAX_MESSAGE_ID, nan_ok=False, whole=True)
    },
    M.MAV_CMD_SET_MESSAGE_INTERVAL: {
        1: Bound("message id", 0, MAX_STREAM_ID, nan_ok=False, whole=True),
        2: Bound("interval", -1.0, MAX_INTERVAL_US, nan_ok=False),
    },
    M.MAV_CMD_GET_MESSAGE_INTERVAL: {
        1: Bound("message id", 0, MAX_STREAM_ID, nan_ok=False, whole=True)
    },
    M.MAV_CMD_IMAGE_START_CAPTURE: {
        2: Bound("interval", 0.0, 3600.0),
        3: Bound("image count", 0, MAX_IMAGES, nan_ok=False, whole=True),
        4: Bound("sequence", 0, 2**31 - 1, whole=True),
    },
    M.MAV_CMD_DO_SET_CAM_TRIGG_DIST: {
        1: Bound("distance", -1.0, MAX_TRIGGER_DISTANCE_M, nan_ok=False),
        2: Bound("shutter time", -1.0, 3000.0),
        3: Bound("trigger once", -1.0, 1.0),
    },
    M.MAV_CMD_DO_SET_CAM_TRIGG_INTERVAL: {
        1: Bound("interval", -1.0, 10_000.0, nan_ok=False),
        2: Bound("shutter time", -1.0, 3000.0),
    },
    M.MAV_CMD_DO_TRIGGER_CONTROL: {1: UNIT, 2: UNIT, 3: UNIT},
    M.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW: {
        1: Bound("pitch", -180.0, 180.0),
        2: Bound("yaw", -360.0, 360.0),
        3: Bound("pitch rate", -360.0, 360.0),
        4: Bound("yaw rate", -360.0, 360.0),
        5: Bound("flags", 0, 2**32 - 1, whole=True),
        7: GIMBAL_DEVICE,
    },
    M.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE: {
        1: CONTROL_ID,
        2: CONTROL_ID,
        3: CONTROL_ID,
        4: CONTROL_ID,
        7: GIMBAL_DEVICE,
    },
}


def refusal(command: int, params: Sequence[float]) -> str | None:
    """Why `params` cannot be acted on for `command`, or None when every value is in bounds."""
    rules = RULES.get(command, {})
    for index, value in enumerate(params, start=1):
        bound = rules.get(index)
        if bound is None:
            if math.isinf(value):
                return f"param{index} is {value}"
        elif bound.refuses(value):
            return (
                f"param{index} ({bound.name}) {value:g} outside {bound.low:g}..{bound.high:g}"
                + (" (whole number)" if bound.whole else "")
                + ("" if bound.nan_ok else ", required")
            )
    return None
