"""Commands for the vehicle's payload: the camera (compid 100), the autopilot's camera
trigger and gimbal manager (compid 1), and the gimbal device (compid 154). Sans-IO: each
handler takes a decoded command and returns (MAV_RESULT or None for "no answer", outputs).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import structlog

from mavlink_sim import trigger
from mavlink_sim.bounds import Command, int_or_none
from mavlink_sim.camera import CAMERA_REQUESTS, LEGACY_CAMERA_REQUESTS, Camera
from mavlink_sim.dialect import AUTOPILOT_COMPID, CAMERA_COMPID, MAVLinkMessage, mavlink
from mavlink_sim.events import CaptureRequested, Event
from mavlink_sim.gimbal import GIMBAL_COMPID, Gimbal
from mavlink_sim.rotation import to_euler
from mavlink_sim.telemetry import Now
from mavlink_sim.trigger import CameraTrigger
from mavlink_sim.vehicle import Vehicle

M = mavlink
log = structlog.get_logger()

Outgoing = tuple[int, MAVLinkMessage]
Output = Outgoing | Event
Result = tuple[int | None, Sequence[Output]]


Handler = Callable[[Command, Now], Result]


class PayloadCommands:
    """The handlers of the payload's commands, per component."""

    def __init__(
        self,
        *,
        camera: Camera,
        trigger: CameraTrigger,
        gimbal: Gimbal | None,
        vehicle: Vehicle,
    ) -> None:
        self.camera = camera
        self.trigger = trigger
        self.gimbal = gimbal
        self.vehicle = vehicle

    def autopilot_handlers(self) -> dict[int, Handler]:
        handlers: dict[int, Handler] = {cmd: self._trigger_command for cmd in trigger.COMMANDS}
        handlers[M.MAV_CMD_IMAGE_START_CAPTURE] = self._image_start
        handlers[M.MAV_CMD_IMAGE_STOP_CAPTURE] = self._image_stop
        if self.gimbal is not None:
            handlers[M.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE] = self._gimbal_configure
            handlers[M.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW] = self._gimbal_pitchyaw
        return handlers

    def camera_handlers(self) -> dict[int, Handler]:
        return {
            M.MAV_CMD_IMAGE_START_CAPTURE: self._image_start,
            M.MAV_CMD_IMAGE_STOP_CAPTURE: self._image_stop,
            M.MAV_CMD_SET_CAMERA_MODE: self._camera_mode,
            M.MAV_CMD_REQUEST_MESSAGE: self._camera_request,
            **{cmd: self._legacy_camera_request for cmd in LEGACY_CAMERA_REQUESTS},
        }

    def gimbal_device_handlers(self) -> dict[int, Handler]:
        return {} if self.gimbal is None else {M.MAV_CMD_REQUEST_MESSAGE: self._gimbal_request}

    def manager_information(self, now: Now) -> MAVLinkMessage:
        assert self.gimbal is not None
        return self.gimbal.manager_information(now.boot_ms)

    # --- camera -------------------------------------------------------------------------

    def _image_start(self, req: Command, now: Now) -> Result:
        count = int(req.p(3))
        interval = req.p(2) if math.isfinite(req.p(2)) else 0.0
        if not self.camera.start(interval, count, now.sim):
            return M.MAV_RESULT_DENIED, []
        return M.MAV_RESULT_ACCEPTED, [CaptureRequested("command")] if count == 1 else []

    def _image_stop(self, req: Command, now: Now) -> Result:
        self.camera.stop()
        return M.MAV_RESULT_ACCEPTED, []

    def _camera_mode(self, req: Command, now: Now) -> Result:
        ok = req.p(2) == M.CAMERA_MODE_IMAGE
        return (M.MAV_RESULT_ACCEPTED if ok else M.MAV_RESULT_DENIED), []

    def _camera_request(self, req: Command, now: Now) -> Result:
        msg_id = int_or_none(req.p(1))
        if msg_id == M.MAVLINK_MSG_ID_CAMERA_IMAGE_CAPTURED:
            index = int_or_none(req.p(2))
            replay = None if index is None else self.camera.replay(index)
            if replay is None:
                return M.MAV_RESULT_DENIED, []
            return M.MAV_RESULT_ACCEPTED, [(CAMERA_COMPID, replay)]
        name = CAMERA_REQUESTS.get(msg_id if msg_id is not None else -1)
        if name is None:
            return M.MAV_RESULT_UNSUPPORTED, []
        return M.MAV_RESULT_ACCEPTED, [(CAMERA_COMPID, getattr(self.camera, name)(now.boot_ms))]

    def _legacy_camera_request(self, req: Command, now: Now) -> Result:
        name = LEGACY_CAMERA_REQUESTS[req.command]
        return M.MAV_RESULT_ACCEPTED, [(CAMERA_COMPID, getattr(self.camera, name)(now.boot_ms))]

    # --- camera trigger -----------------------------------------------------------------

    def _trigger_command(self, req: Command, now: Now) -> Result:
        if not self.trigger.command(req.command, req.p(1), req.p(2), req.p(3), req.p(5)):
            log.warning("camera_trigger_off", command=req.command, reason="TRIG_MODE is 0")
            return None, []  # no trigger driver runs: PX4 leaves the command unanswered
        return M.MAV_RESULT_ACCEPTED, []

    # --- gimbal -------------------------------------------------------------------------

    def _gimbal_configure(self, req: Command, now: Now) -> Result:
        assert self.gimbal is not None
        before = self.gimbal.primary
        self.gimbal.configure(req.p(1), req.p(2), req.sender)
        if self.gimbal.primary != before:
            log.info("gimbal_control", primary=self.gimbal.primary, previous=before)
        # The new controller learns it at once, not at the next 1 Hz status.
        return M.MAV_RESULT_ACCEPTED, [
            (AUTOPILOT_COMPID, self.gimbal.manager_status(now.boot_ms))
        ]

    def _gimbal_pitchyaw(self, req: Command, now: Now) -> Result:
        gimbal = self.gimbal
        assert gimbal is not None
        if not gimbal.in_control(req.sender):
            return M.MAV_RESULT_DENIED, []
        flags = int_or_none(req.p(5)) or 0
        ok = gimbal.point(
            roll=0.0,
            pitch=math.radians(req.p(1)),
            yaw=math.radians(req.p(2)),
            rates=(math.nan, math.radians(req.p(3)), math.radians(req.p(4))),
            flags=flags,
            heading=self.vehicle.heading,
        )
        return (M.MAV_RESULT_ACCEPTED if ok else M.MAV_RESULT_DENIED), []

    def set_attitude(self, msg: MAVLinkMessage, sender: tuple[int, int]) -> None:
        """GIMBAL_MANAGER_SET_ATTITUDE (a message: ignored, and counted, when refused)."""
        gimbal = self.gimbal
        if gimbal is None or msg.target_component not in (AUTOPILOT_COMPID, 0):
            return
        q = tuple(float(v) for v in msg.q)
        angles = (
            to_euler((q[0], q[1], q[2], q[3]))
            if all(math.isfinite(v) for v in q)
            else (math.nan,) * 3
        )
        rates = (msg.angular_velocity_x, msg.angular_velocity_y, msg.angular_velocity_z)
        accepted = gimbal.in_control(sender) and gimbal.point(
            roll=angles[0],
            pitch=angles[1],
            yaw=angles[2],
            rates=rates,
            flags=msg.flags,
            heading=self.vehicle.heading,
        )
        if not accepted:
            gimbal.ignored += 1
            if gimbal.ignored <= 5 or gimbal.ignored % 100 == 0:
                log.info("gimbal_set_attitude_ignored", sender=sender, total=gimbal.ignored)

    def _gimbal_request(self, req: Command, now: Now) -> Result:
        gimbal = self.gimbal
        assert gimbal is not None
        msg_id = int_or_none(req.p(1))
        if msg_id == M.MAVLINK_MSG_ID_GIMBAL_DEVICE_INFORMATION:
            return M.MAV_RESULT_ACCEPTED, [(GIMBAL_COMPID, gimbal.device_information(now.boot_ms))]
        if msg_id == M.MAVLINK_MSG_ID_GIMBAL_DEVICE_ATTITUDE_STATUS:
            v = self.vehicle
            status = gimbal.attitude_status(now.boot_ms, v.heading, v.yaw_rate)
            return M.MAV_RESULT_ACCEPTED, [(GIMBAL_COMPID, status)]
        return M.MAV_RESULT_UNSUPPORTED, []
