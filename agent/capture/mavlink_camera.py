"""A MAVLink camera (camera protocol v2): each shot is one `MAV_CMD_IMAGE_START_CAPTURE`
(MAVSDK's camera plugin `take_photo`), and the frame's pose is the camera's own report of
that exposure, `CAMERA_IMAGE_CAPTURED` (position, altitudes, the camera's attitude
quaternion, time), not the telemetry read before the trigger. The vehicle's own attitude
(flight yaw, pitch, roll) stays the telemetry's at the trigger: the report does not carry it.

Pairing (`ReportMatcher`, sans-IO): PX4 with a MAVLink camera reports each exposure twice,
from the autopilot (compid 1) and from the camera (compid 100); only the camera's count,
and an image index once. The camera's reports answer the triggers in the order they were
sent. A trigger given up on (no report within the timeout) keeps its place for `late_s`
more, so its late report is not taken for the next trigger's.

The image bytes come from an image source given the reported pose: in the simulation the
sim camera renders the view at that pose (`quality.synth.render_view`, the one rendering
path every sim frame takes); in the field, the folder the camera writes its files to,
matched by the exposure's time (`agent.capture.folder_camera`).
"""

from __future__ import annotations

import asyncio
import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Protocol

import structlog

from agent.capture.sources import Camera, CameraError, Exposure, Shot
from survey.attitude import camera_angles

log = structlog.get_logger(__name__)

CAMERA_COMPID = 100  # MAV_COMP_ID_CAMERA
LATE_S = 10.0
"""A trigger given up on still owns the next report this long (wall)."""
MIN_ALT_M, MAX_ALT_M = -1000.0, 20_000.0  # what a capture record takes (agent.capture.sidecar)
MIN_EPOCH_S, MAX_EPOCH_S = 1.0, 1e11


@dataclass(frozen=True)
class CameraReport:
    """One CAMERA_IMAGE_CAPTURED: who sent it, the image index, whether the exposure
    succeeded, when (epoch seconds, 0 unknown), where, the camera's attitude quaternion
    (w, x, y, z; earth frame) and the file the camera wrote."""

    component_id: int
    index: int
    ok: bool
    at: float
    lat: float
    lon: float
    abs_alt_m: float
    rel_alt_m: float
    q: tuple[float, float, float, float]
    file_url: str = ""


@dataclass
class _Trigger:
    token: int
    given_up_at: float | None = None


class ReportMatcher:
    """Pairs triggers with the camera's reports (see the module docstring)."""

    def __init__(self, camera_compid: int = CAMERA_COMPID, late_s: float = LATE_S) -> None:
        self.camera_compid = camera_compid
        self.late_s = late_s
        self._queue: deque[_Trigger] = deque()
        self._seen: set[int] = set()
        self._tokens = 0

    def trigger(self) -> int:
        """A trigger about to be sent; its token."""
        self._tokens += 1
        self._queue.append(_Trigger(self._tokens))
        return self._tokens

    def cancel(self, token: int) -> None:
        """The trigger was not sent (the command was refused): it gets no report."""
        self._queue = deque(t for t in self._queue if t.token != token)

    def give_up(self, token: int, now: float) -> None:
        """No report came in time; a late one is still this trigger's for `late_s`."""
        for t in self._queue:
            if t.token == token:
                t.given_up_at = now

    def report(self, r: CameraReport, now: float) -> int | None:
        """The token of the trigger `r` answers (None: another component's report, an index
        already seen, or no trigger waiting; a given-up trigger's answer is consumed too)."""
        if r.component_id != self.camera_compid or r.index in self._seen:
            return None
        self._seen.add(r.index)
        while self._queue and self._queue[0].given_up_at is not None \
                and now - self._queue[0].given_up_at > self.late_s:
            self._queue.popleft()
        if not self._queue:
            return None
        return self._queue.popleft().token


def shot_from_report(shot: Shot, r: CameraReport) -> Shot:
    """The shot with the exposure's pose from the camera's report; what the report does not
    know, or gives beyond what a camera can report (a NaN, a latitude past the pole, a time
    before 1970), stays the telemetry's."""
    def plausible(value: float, low: float, high: float, fallback: float) -> float:
        return value if math.isfinite(value) and low <= value <= high else fallback

    try:
        yaw, pitch, roll = camera_angles(*r.q)
    except ValueError:
        yaw, pitch, roll = shot.gimbal_yaw_deg, shot.gimbal_pitch_deg, shot.gimbal_roll_deg
    located = (plausible(r.lat, -90.0, 90.0, math.nan), plausible(r.lon, -180.0, 180.0, math.nan))
    if not all(math.isfinite(v) for v in located) or located == (0.0, 0.0):
        located = (shot.lat, shot.lon)
    return replace(
        shot, lat=located[0], lon=located[1],
        rel_alt_m=plausible(r.rel_alt_m, MIN_ALT_M, MAX_ALT_M, shot.rel_alt_m),
        abs_alt_m=plausible(r.abs_alt_m, MIN_ALT_M, MAX_ALT_M, shot.abs_alt_m),
        at=plausible(r.at, MIN_EPOCH_S, MAX_EPOCH_S, shot.at), gimbal_yaw_deg=yaw,
        gimbal_pitch_deg=pitch, gimbal_roll_deg=roll, pose_source="camera")


class CameraLink(Protocol):
    """The MAVLink side of a camera: send one capture command, hear every capture report."""

    def on_capture(self, listener: Callable[[CameraReport], None]) -> None: ...

    async def take_photo(self, component_id: int) -> None:
        """IMAGE_START_CAPTURE to the camera; CameraError when refused."""
        ...


class MavlinkCamera:
    """Shoots through a MAVLink camera and takes the image from `images` at the pose the
    camera reported."""

    def __init__(self, link: CameraLink, images: Camera, timeout_s: float, *,
                 camera_compid: int = CAMERA_COMPID, drone_id: str = "") -> None:
        self.kind = images.kind
        self._link = link
        self._images = images
        self._timeout_s = timeout_s
        self._matcher = ReportMatcher(camera_compid)
        self._waiting: dict[int, asyncio.Future[CameraReport]] = {}
        self._log = log.bind(drone_id=drone_id)
        link.on_capture(self._heard)

    def _heard(self, r: CameraReport) -> None:
        token = self._matcher.report(r, asyncio.get_running_loop().time())
        future = self._waiting.pop(token, None) if token is not None else None
        if future is not None and not future.done():
            future.set_result(r)
        elif token is not None:
            self._log.warning("camera_report_late", index=r.index,
                              reason="its trigger was given up on")

    async def grab(self, shot: Shot) -> Exposure:
        loop = asyncio.get_running_loop()
        token = self._matcher.trigger()
        answer: asyncio.Future[CameraReport] = loop.create_future()
        self._waiting[token] = answer
        try:
            await self._link.take_photo(self._matcher.camera_compid)
            report = await asyncio.wait_for(asyncio.shield(answer), self._timeout_s)
        except CameraError:
            self._matcher.cancel(token)
            raise
        except TimeoutError:
            self._matcher.give_up(token, loop.time())
            raise CameraError(f"no CAMERA_IMAGE_CAPTURED within {self._timeout_s:g} s of "
                              "the trigger") from None
        finally:
            self._waiting.pop(token, None)
        if not report.ok:
            raise CameraError(f"the camera reported image {report.index} failed")
        posed = shot_from_report(shot, report)
        image = await self._images.grab(posed)
        return Exposure(image.pixels, posed, image.original)

    async def close(self) -> None:
        await self._images.close()
