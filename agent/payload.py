"""The drone's payload through MAVSDK 4: its MAVLink camera (the camera plugin: capture
commands, every CAMERA_IMAGE_CAPTURED) and its gimbal (gimbal protocol v2: take primary
control, hold the configured pitch, the reported attitude kept in the telemetry).

It rides on the autopilot's MAVSDK system (`Autopilot.system`), its reports followed by the
autopilot's telemetry plumbing (`Autopilot.follow`); `close` ends them and destroys its
plugins before the autopilot destroys its own.
A vehicle without a gimbal or a camera is told apart from a refusal: no gimbal is logged
once and the captures record the configured pitch (the setpoint); a refused setpoint (an
angle beyond the gimbal's limits, control held by another) is logged with the reason.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator, Callable
from typing import Any

import structlog
from mavsdk.asyncio.plugins.camera import CameraAsync
from mavsdk.asyncio.plugins.gimbal import GimbalAsync
from mavsdk.plugins.camera import CameraError as MavsdkCameraError
from mavsdk.plugins.gimbal import ControlMode, GimbalError, GimbalMode, SendMode

from agent.autopilot import Autopilot
from agent.capture.mavlink_camera import CameraReport
from agent.capture.sources import CameraError
from survey.attitude import camera_angles

log = structlog.get_logger(__name__)

GIMBAL_FOUND_S = 5.0  # a gimbal announces itself within this of the link coming up (wall)
GIMBAL_SETTLE_S = 5.0  # a gimbal reaches its setpoint within this (wall)
SETPOINT_TOLERANCE_DEG = 1.0
US_PER_S = 1e6


def capture_report(info: Any) -> CameraReport:
    """MAVSDK's CaptureInfo as a `CameraReport`."""
    p, q = info.position, info.attitude_quaternion
    return CameraReport(int(info.component_id), int(info.index), bool(info.is_success),
                        info.time_utc_us / US_PER_S, float(p.latitude_deg),
                        float(p.longitude_deg), float(p.absolute_altitude_m),
                        float(p.relative_altitude_m), (q.w, q.x, q.y, q.z),
                        str(info.file_url or ""))


class MavsdkPayload:
    """The camera and gimbal of `autopilot`'s vehicle (see the module docstring)."""

    def __init__(self, autopilot: Autopilot, *, drone_id: str = "") -> None:
        self.autopilot = autopilot
        self._camera: CameraAsync | None = None
        self._gimbal: GimbalAsync | None = None
        self._listeners: list[Callable[[CameraReport], None]] = []
        self._tasks: set[asyncio.Task[None]] = set()
        self._log = log.bind(drone_id=drone_id)

    async def start(self) -> None:
        """Build the plugins on the connected autopilot and follow their reports."""
        system = self.autopilot.system
        if system is None:
            raise CameraError("payload: the autopilot is not connected")
        self._camera = camera = CameraAsync(system)
        self._gimbal = gimbal = GimbalAsync(system)
        self._tasks = {self.autopilot.follow(camera.subscribe_capture_info(), self._on_capture),
                       self.autopilot.follow(gimbal.subscribe_attitude(),
                                             self._on_gimbal_attitude)}

    # -- camera -----------------------------------------------------------------------------

    def on_capture(self, listener: Callable[[CameraReport], None]) -> None:
        self._listeners.append(listener)

    async def take_photo(self, component_id: int) -> None:
        if self._camera is None:
            raise CameraError("MAVLink camera: the autopilot link is not up yet")
        try:
            await self._camera.take_photo(component_id)
        except MavsdkCameraError as exc:
            raise CameraError(f"MAVLink camera {component_id}: {exc.result.name}") from None

    def _on_capture(self, info: Any) -> None:
        report = capture_report(info)
        for listener in self._listeners:
            listener(report)

    # -- gimbal -----------------------------------------------------------------------------

    async def hold_gimbal(self, pitch_deg: float) -> bool:
        """Take primary control of the gimbal and hold `pitch_deg` (yaw following the
        vehicle, level roll); False when there is no gimbal or it refused (logged)."""
        gimbal = self._gimbal
        if gimbal is None:
            return False
        try:
            gimbals = await asyncio.wait_for(
                _first(gimbal.subscribe_gimbal_list(), lambda g: len(g.gimbals) > 0),
                GIMBAL_FOUND_S)
        except TimeoutError:
            self._log.info("no_gimbal", pitch_recorded="the configured gimbal_pitch_deg",
                           pitch_deg=pitch_deg)
            return False
        gimbal_id = int(gimbals.gimbals[0].gimbal_id)
        try:
            await gimbal.take_control(gimbal_id, ControlMode.PRIMARY)
            await gimbal.set_angles(gimbal_id, 0.0, pitch_deg, 0.0, GimbalMode.YAW_FOLLOW,
                                    SendMode.ONCE)
        except GimbalError as exc:
            self._log.warning("gimbal_setpoint_refused", pitch_deg=pitch_deg,
                              result=exc.result.name)
            return False
        telemetry = self.autopilot.telemetry
        settled = await self.autopilot.wait_for(
            lambda t: abs(t.gimbal_pitch_deg - pitch_deg) <= SETPOINT_TOLERANCE_DEG,
            GIMBAL_SETTLE_S)
        self._log.info("gimbal_held", pitch_deg=pitch_deg, settled=settled,
                       reported_pitch_deg=round(telemetry.gimbal_pitch_deg, 2))
        return True

    def _on_gimbal_attitude(self, attitude: Any) -> None:
        q = attitude.quaternion_north
        try:
            yaw, pitch, roll = camera_angles(q.w, q.x, q.y, q.z)
        except ValueError:
            return
        t = self.autopilot.telemetry
        t.gimbal_yaw_deg, t.gimbal_pitch_deg, t.gimbal_roll_deg = yaw, pitch, roll

    async def close(self) -> None:
        for task in self._tasks:
            task.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)
        self._tasks.clear()
        doomed = [p for p in (self._camera, self._gimbal) if p is not None]
        self._camera = self._gimbal = None
        for plugin in doomed:
            await asyncio.get_running_loop().run_in_executor(None, plugin.destroy)


async def _first(stream: AsyncIterator[Any], accept: Callable[[Any], bool]) -> Any:
    try:
        async for item in stream:
            if accept(item):
                return item
    finally:
        with contextlib.suppress(Exception):
            await stream.aclose()  # type: ignore[attr-defined]
    raise TimeoutError("the stream ended")
