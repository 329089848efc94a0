"""Events the sans-IO parts hand to the autopilot, besides MAVLink messages to send."""

from __future__ import annotations

from dataclasses import dataclass

from mavlink_sim.camera import Pose
from mavlink_sim.dialect import mavlink

INFO = mavlink.MAV_SEVERITY_INFO
WARNING = mavlink.MAV_SEVERITY_WARNING
CRITICAL = mavlink.MAV_SEVERITY_CRITICAL
EMERGENCY = mavlink.MAV_SEVERITY_EMERGENCY


@dataclass(frozen=True)
class StatusText:
    """A STATUSTEXT to the ground (PX4 ends its texts with a tab, the events-system marker)."""

    severity: int
    text: str


@dataclass(frozen=True)
class MissionReplaced:
    """A mission of `mission_type` was stored (uploaded or cleared); `current` is its start."""

    mission_type: int
    current: int


@dataclass(frozen=True)
class MissionCurrentRequested:
    """The ground asked to make item `seq` the current one."""

    seq: int


@dataclass(frozen=True)
class MissionCurrentChanged:
    seq: int


@dataclass(frozen=True)
class MissionItemReached:
    seq: int


@dataclass(frozen=True)
class CaptureRequested:
    """Take one picture (from a command, a mission item or the trigger), at `pose` when the
    exposure was earlier in the step than now."""

    reason: str
    pose: Pose | None = None


@dataclass(frozen=True)
class MissionCommand:
    """A payload command of a mission item (camera trigger, image capture), run as if sent."""

    command: int
    params: tuple[float, float, float, float, float, float, float]


Event = (
    StatusText
    | MissionReplaced
    | MissionCurrentRequested
    | MissionCurrentChanged
    | MissionItemReached
    | CaptureRequested
    | MissionCommand
)
