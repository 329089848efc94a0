"""PX4 flight modes and how PX4 encodes them in HEARTBEAT.custom_mode (main<<16 | sub<<24)."""

from __future__ import annotations

import enum
import math

from mavlink_sim.dialect import mavlink

PX4_MAIN_MANUAL = 1
PX4_MAIN_ALTCTL = 2
PX4_MAIN_POSCTL = 3
PX4_MAIN_AUTO = 4
PX4_MAIN_ACRO = 5
PX4_MAIN_OFFBOARD = 6
PX4_MAIN_STABILIZED = 7

PX4_AUTO_READY = 1
PX4_AUTO_TAKEOFF = 2
PX4_AUTO_LOITER = 3
PX4_AUTO_MISSION = 4
PX4_AUTO_RTL = 5
PX4_AUTO_LAND = 6


class FlightMode(enum.Enum):
    """The PX4 modes the stub flies, valued by their (main, sub) custom-mode pair."""

    TAKEOFF = (PX4_MAIN_AUTO, PX4_AUTO_TAKEOFF)
    HOLD = (PX4_MAIN_AUTO, PX4_AUTO_LOITER)
    MISSION = (PX4_MAIN_AUTO, PX4_AUTO_MISSION)
    RTL = (PX4_MAIN_AUTO, PX4_AUTO_RTL)
    LAND = (PX4_MAIN_AUTO, PX4_AUTO_LAND)

    @property
    def custom_mode(self) -> int:
        main, sub = self.value
        return (main << 16) | (sub << 24)


# Modes PX4 knows but that need a pilot or an offboard setpoint stream, which the stub has
# not: switching to them is refused the way PX4 refuses them without manual control input.
PILOT_MODES = {
    PX4_MAIN_MANUAL: "Manual",
    PX4_MAIN_ALTCTL: "Altitude",
    PX4_MAIN_POSCTL: "Position",
    PX4_MAIN_ACRO: "Acro",
    PX4_MAIN_OFFBOARD: "Offboard",
    PX4_MAIN_STABILIZED: "Stabilized",
}

_AUTO_SUBMODES = {mode.value[1]: mode for mode in FlightMode}

BASE_MODE_AUTO = (
    mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    | mavlink.MAV_MODE_FLAG_AUTO_ENABLED
    | mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
    | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
)


class ModeRequest(enum.Enum):
    """How a DO_SET_MODE request decodes."""

    FLYABLE = "flyable"
    NEEDS_PILOT = "needs-pilot"
    UNKNOWN = "unknown"


def decode_set_mode(
    base_mode: float, main: float, sub: float
) -> tuple[ModeRequest, FlightMode | None]:
    """Decode DO_SET_MODE params as PX4's commander does (custom mode, or base-mode flags)."""
    if not all(map(_is_byte, (base_mode, main, sub))):
        return ModeRequest.UNKNOWN, None
    base, main_i, sub_i = int(base_mode), int(main), int(sub)
    if base & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        if main_i == PX4_MAIN_AUTO:
            if sub_i == 0:
                return ModeRequest.FLYABLE, FlightMode.MISSION
            mode = _AUTO_SUBMODES.get(sub_i)
            return (ModeRequest.FLYABLE, mode) if mode else (ModeRequest.UNKNOWN, None)
        if main_i in PILOT_MODES:
            return ModeRequest.NEEDS_PILOT, None
        return ModeRequest.UNKNOWN, None
    if base & mavlink.MAV_MODE_FLAG_AUTO_ENABLED:
        return ModeRequest.FLYABLE, FlightMode.MISSION
    if base & mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED:
        return ModeRequest.NEEDS_PILOT, None
    return ModeRequest.UNKNOWN, None


def pilot_mode_name(main: float) -> str:
    """Human name of a pilot mode for the refusal text."""
    try:
        return PILOT_MODES.get(int(main), "that mode")
    except (ValueError, OverflowError):
        return "that mode"


def _is_byte(value: float) -> bool:
    return not math.isnan(value) and 0 <= value <= 255
