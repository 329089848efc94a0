"""Gimbal protocol v2: PX4's gimbal manager (on the autopilot, compid 1) driving a MAVLink
gimbal device (compid 154), as PX4 runs them with MNT_MODE_IN=4, MNT_MODE_OUT=2 (sans-IO).

The manager announces GIMBAL_MANAGER_INFORMATION (the device's limits, on request) and
GIMBAL_MANAGER_STATUS (who is in control); it obeys MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE
(take or release primary control: an id, -1 leave, -2 the autopilot itself, -3 release if
held by the sender), MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW and the GIMBAL_MANAGER_SET_ATTITUDE
message, from whoever holds primary control only (PX4 denies the command and ignores the
message otherwise). Unlike PX4, which clamps an angle beyond the device's range, the stub
refuses it: the command with MAV_RESULT_DENIED, the message by ignoring it (counted), the
attitude unchanged. A NaN angle keeps that axis where it is, or turns it at the given rate.

The device (HEARTBEAT type GIMBAL, GIMBAL_DEVICE_INFORMATION on request, and
GIMBAL_DEVICE_ATTITUDE_STATUS streamed) slews at SLEW_DEG_S toward the setpoint and holds
roll and pitch level (stabilised); yaw follows the vehicle, or with YAW_LOCK holds an earth
heading. Its attitude is reported in the vehicle frame (flag YAW_IN_VEHICLE_FRAME).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mavlink_sim.dialect import MAVLinkMessage, mavlink
from mavlink_sim.rotation import Quaternion, from_euler, wrap_pi

M = mavlink
GIMBAL_COMPID: int = M.MAV_COMP_ID_GIMBAL
SLEW_DEG_S = 90.0
ROLL_LIMIT_DEG = 30.0
PITCH_MIN_DEG = -90.0
PITCH_MAX_DEG = 30.0
YAW_LIMIT_DEG = 180.0
DEVICE_CAPS = (
    M.GIMBAL_DEVICE_CAP_FLAGS_HAS_NEUTRAL
    | M.GIMBAL_DEVICE_CAP_FLAGS_HAS_ROLL_AXIS
    | M.GIMBAL_DEVICE_CAP_FLAGS_HAS_ROLL_LOCK
    | M.GIMBAL_DEVICE_CAP_FLAGS_HAS_PITCH_AXIS
    | M.GIMBAL_DEVICE_CAP_FLAGS_HAS_PITCH_LOCK
    | M.GIMBAL_DEVICE_CAP_FLAGS_HAS_YAW_AXIS
    | M.GIMBAL_DEVICE_CAP_FLAGS_HAS_YAW_FOLLOW
    | M.GIMBAL_DEVICE_CAP_FLAGS_HAS_YAW_LOCK
)
RELEASE = -3
SELF = -2
LEAVE = -1


def _fixed(text: str) -> bytes:
    return text.encode()[:32]


@dataclass
class Axis:
    """One axis: where it points (rad), where it is asked to point, or a rate to turn at."""

    angle: float = 0.0
    target: float = 0.0
    rate: float | None = None


class Gimbal:
    """Manager and device state of the vehicle's one gimbal; advanced by `step`."""

    def __init__(self, sysid: int) -> None:
        self.sysid = sysid
        self.roll, self.pitch, self.yaw = Axis(), Axis(), Axis()
        self.yaw_lock = False
        self._locked_heading = 0.0
        self.primary: tuple[int, int] = (0, 0)
        self.ignored = 0
        self.limits = {
            "roll": (-math.radians(ROLL_LIMIT_DEG), math.radians(ROLL_LIMIT_DEG)),
            "pitch": (math.radians(PITCH_MIN_DEG), math.radians(PITCH_MAX_DEG)),
            "yaw": (-math.radians(YAW_LIMIT_DEG), math.radians(YAW_LIMIT_DEG)),
        }

    # --- control ------------------------------------------------------------------------

    def configure(self, p1: float, p2: float, sender: tuple[int, int]) -> None:
        """DO_GIMBAL_MANAGER_CONFIGURE's primary-control part (PX4 keeps no secondary).
        PX4 releases each id that matches the sender's; here the pair must match, so an
        agent on another system with the same component id cannot half-release it."""
        held_by_sender = self.primary == sender
        sysid = self._control_id(p1, self.primary[0], self.sysid, held_by_sender)
        compid = self._control_id(p2, self.primary[1], M.MAV_COMP_ID_AUTOPILOT1, held_by_sender)
        self.primary = (sysid, compid)

    @staticmethod
    def _control_id(param: float, current: int, own: int, held_by_sender: bool) -> int:
        value = round(param) if math.isfinite(param) else LEAVE
        if 0 <= value <= 255:
            return value
        if value == SELF:
            return own
        if value == RELEASE:
            return 0 if held_by_sender else current
        return current

    def in_control(self, sender: tuple[int, int]) -> bool:
        return sender == self.primary

    def point(
        self,
        *,
        roll: float,
        pitch: float,
        yaw: float,
        rates: tuple[float, float, float],
        flags: int,
        heading: float,
    ) -> bool:
        """Aim at (roll, pitch, yaw) radians, NaN = keep or use the rate; False if beyond
        the device's range (nothing changes then)."""
        lock = bool(flags & M.GIMBAL_MANAGER_FLAGS_YAW_LOCK)
        if flags & M.GIMBAL_MANAGER_FLAGS_NEUTRAL:
            roll, pitch, yaw, rates, lock = 0.0, 0.0, 0.0, (math.nan,) * 3, False
        relative_yaw = wrap_pi(yaw - heading) if lock and math.isfinite(yaw) else yaw
        for name, value in (("roll", roll), ("pitch", pitch), ("yaw", relative_yaw)):
            low, high = self.limits[name]
            if math.isfinite(value) and not low - 1e-6 <= value <= high + 1e-6:
                return False
        for axis, value, rate in (
            (self.roll, roll, rates[0]),
            (self.pitch, pitch, rates[1]),
            (self.yaw, yaw, rates[2]),
        ):
            if math.isfinite(value):
                axis.target, axis.rate = value, None
            elif math.isfinite(rate):
                axis.target, axis.rate = axis.angle, rate
        self.yaw_lock = lock
        if lock and math.isfinite(yaw):
            self._locked_heading = yaw
            self.yaw.target = relative_yaw
        return True

    def step(self, dt: float, heading: float) -> None:
        """Slew toward the setpoints for `dt` simulated seconds, the vehicle at `heading`."""
        if self.yaw_lock and self.yaw.rate is None:
            low, high = self.limits["yaw"]
            self.yaw.target = max(low, min(high, wrap_pi(self._locked_heading - heading)))
        max_turn = math.radians(SLEW_DEG_S) * dt
        for name, axis in (("roll", self.roll), ("pitch", self.pitch), ("yaw", self.yaw)):
            low, high = self.limits[name]
            if axis.rate is not None:
                axis.target = max(low, min(high, axis.target + axis.rate * dt))
            error = axis.target - axis.angle
            axis.angle += max(-max_turn, min(max_turn, error))

    def quaternion(self) -> Quaternion:
        """The camera's attitude relative to the vehicle's heading, level-stabilised."""
        return from_euler(self.roll.angle, self.pitch.angle, self.yaw.angle)

    # --- messages -----------------------------------------------------------------------

    def heartbeat(self) -> MAVLinkMessage:
        return M.MAVLink_heartbeat_message(
            M.MAV_TYPE_GIMBAL, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE, 3
        )

    def manager_information(self, boot_ms: int) -> MAVLinkMessage:
        (r0, r1), (p0, p1), (y0, y1) = (self.limits[k] for k in ("roll", "pitch", "yaw"))
        return M.MAVLink_gimbal_manager_information_message(
            boot_ms, DEVICE_CAPS, GIMBAL_COMPID, r0, r1, p0, p1, y0, y1
        )

    def device_information(self, boot_ms: int) -> MAVLinkMessage:
        (r0, r1), (p0, p1), (y0, y1) = (self.limits[k] for k in ("roll", "pitch", "yaw"))
        return M.MAVLink_gimbal_device_information_message(
            boot_ms,
            _fixed("pvswarm"),
            _fixed("SimGimbal 3-axis"),
            b"",
            1,
            1,
            0x5056_4742_0000_0000 | self.sysid,
            DEVICE_CAPS,
            0,
            r0,
            r1,
            p0,
            p1,
            y0,
            y1,
            0,
            0,
        )

    def device_flags(self) -> int:
        flags: int = (
            M.GIMBAL_DEVICE_FLAGS_ROLL_LOCK
            | M.GIMBAL_DEVICE_FLAGS_PITCH_LOCK
            | M.GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME
        )
        return flags | (M.GIMBAL_DEVICE_FLAGS_YAW_LOCK if self.yaw_lock else 0)

    def manager_status(self, boot_ms: int) -> MAVLinkMessage:
        return M.MAVLink_gimbal_manager_status_message(
            boot_ms, self.device_flags(), GIMBAL_COMPID, *self.primary, 0, 0
        )

    def attitude_status(self, boot_ms: int, heading: float, yaw_rate: float) -> MAVLinkMessage:
        return M.MAVLink_gimbal_device_attitude_status_message(
            0,
            0,
            boot_ms,
            self.device_flags(),
            list(self.quaternion()),
            math.nan,
            math.nan,
            math.nan,
            0,
            wrap_pi(heading),
            yaw_rate,
            0,
        )
