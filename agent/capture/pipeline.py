"""One capture: grab a frame, score it, work out the ground it sees, store it with its sidecar,
and state the outcome.

Rendering, scoring and writing run in the capture executor (OpenCV releases the GIL), so the
event loop keeps flying the drone and talking to peers meanwhile. With the drone's camera
model, each capture's record holds its ground `footprint` (the frame's corners projected on
flat ground from the pose at the shot, `survey.projection`) and its `gsd_cm`; the sidecar
(`agent.capture.sidecar`) and the frame's EXIF/XMP carry the pose.
"""

from __future__ import annotations

import asyncio
import hashlib
import math
import secrets
import time
from concurrent.futures import Executor
from dataclasses import dataclass
from typing import Any

import structlog

import quality
from agent.capture.sources import Camera, CameraError, Shot
from agent.capture.store import CaptureStore
from agent.capture.thumbnail import RejectThumbnails
from agent.kb.facts import InspectionFact, RejectionFact
from survey.camera import CameraModel
from survey.footprints import pose_footprint, ring_lonlat
from survey.geo import EnuFrame
from survey.projection import gsd_at_centre_m

log = structlog.get_logger(__name__)

CM_PER_M = 100.0
GSD_DECIMALS = 4
MAX_CAPTURE_ID_CHARS = 64  # a fact's id
WAYPOINT_DIGEST_CHARS = 10


@dataclass(frozen=True)
class FrameGround:
    """The ground a frame sees: its footprint ring ([lon, lat], closed) and GSD (cm/px)."""

    footprint: list[list[float]]
    gsd_cm: float


def frame_ground(camera: CameraModel | None, shot: Shot) -> FrameGround | None:
    """The ground seen by `camera` at the shot's pose; None without a model, a heading or
    a height above the ground, or when the frame holds the horizon."""
    if camera is None:
        return None
    frame = EnuFrame(shot.lon, shot.lat)
    pose = shot.pose(frame)
    if pose is None:
        return None
    try:
        ring = ring_lonlat(frame, pose_footprint(camera, pose))
        gsd = gsd_at_centre_m(camera, pose) * CM_PER_M
    except ValueError:
        return None
    return FrameGround(ring, round(gsd, GSD_DECIMALS))


@dataclass(frozen=True)
class CaptureOutcome:
    """A scored capture: its id, verdict, reasons and the ground it sees (if known)."""

    fact: InspectionFact | RejectionFact
    report: quality.QualityReport | None
    ground: FrameGround | None = None

    @property
    def ok(self) -> bool:
        return isinstance(self.fact, InspectionFact)

    @property
    def capture_id(self) -> str:
        return self.fact.capture_id

    @property
    def reasons(self) -> tuple[str, ...]:
        return () if isinstance(self.fact, InspectionFact) else self.fact.reasons


def _camera_info(camera: CameraModel | None) -> dict[str, Any] | None:
    if camera is None:
        return None
    return {"name": camera.name, "kind": camera.kind, "width_px": camera.width_px,
            "height_px": camera.height_px, "pixel_pitch_um": camera.pixel_pitch_um,
            "focal_mm": camera.focal_mm, "make": None, "model": None}


def sidecar_meta(drone_id: str, capture_id: str, shot: Shot, *, camera: CameraModel | None,
                 ground: FrameGround | None, report: quality.QualityReport) -> dict[str, Any]:
    """The capture's sidecar fields (`agent.capture.sidecar`), the store adds the rest."""
    yaw = shot.yaw_deg % 360.0 if math.isfinite(shot.yaw_deg) else math.nan
    camera_yaw = shot.camera_yaw_deg % 360.0 if math.isfinite(shot.camera_yaw_deg) else math.nan
    roll = shot.gimbal_roll_deg if math.isfinite(shot.gimbal_roll_deg) else 0.0
    return {
        "capture_id": capture_id, "drone_id": drone_id, "waypoint_id": shot.waypoint_id,
        "shot": shot.shot, "at": shot.at, "lat": shot.lat, "lon": shot.lon,
        "rel_alt_m": shot.rel_alt_m, "abs_alt_m": shot.abs_alt_m,
        "flight_yaw_deg": yaw, "flight_pitch_deg": shot.pitch_deg,
        "flight_roll_deg": shot.roll_deg, "gimbal_pitch_deg": shot.gimbal_pitch_deg,
        "gimbal_roll_deg": roll, "gimbal_yaw_deg": camera_yaw, "pose_source": shot.pose_source,
        "camera": _camera_info(camera),
        "footprint": ground.footprint if ground else None,
        "gsd_cm": ground.gsd_cm if ground else None,
        **report.to_dict(),
    }


class CapturePipeline:
    def __init__(self, drone_id: str, camera: Camera, store: CaptureStore,
                 thresholds: quality.Thresholds, executor: Executor, *,
                 thumbnails: RejectThumbnails | None = None,
                 model: CameraModel | None = None) -> None:
        self.drone_id = drone_id
        self.thumbnails = thumbnails
        self.camera = camera
        self.store = store
        self.thresholds = thresholds
        self.model = model
        self._executor = executor
        self._log = log.bind(drone_id=drone_id)

    def _capture_id(self, shot: Shot) -> str:
        """`<drone>-<waypoint>[-s<shot>]-<random>`, the waypoint replaced by a digest of it
        when the whole would be longer than a fact's id may be."""
        along = "" if shot.shot is None else f"-s{shot.shot}"
        token = secrets.token_hex(4)
        ident = f"{self.drone_id}-{shot.waypoint_id}{along}-{token}"
        if len(ident) <= MAX_CAPTURE_ID_CHARS:
            return ident
        digest = hashlib.sha256(shot.waypoint_id.encode()).hexdigest()[:WAYPOINT_DIGEST_CHARS]
        return f"{self.drone_id}-{digest}{along}-{token}"

    async def capture(self, mission_id: str, shot: Shot) -> CaptureOutcome:
        capture_id = self._capture_id(shot)
        try:
            exposure = await self.camera.grab(shot)
        except CameraError as exc:
            self._log.warning("capture_failed", waypoint=shot.waypoint_id, error=str(exc))
            return CaptureOutcome(RejectionFact(
                shot.waypoint_id, self.drone_id, capture_id, time.time(),
                (f"camera: {exc}",)), None)
        frame, shot = exposure.pixels, exposure.shot
        loop = asyncio.get_running_loop()
        kind = self.camera.kind
        try:
            report = await loop.run_in_executor(
                self._executor, quality.assess, frame, kind, self.thresholds
            )
        except ValueError as exc:
            report = quality.QualityReport(ok=False, kind=kind, reasons=[f"unusable frame: {exc}"])
        ground = frame_ground(self.model, shot)
        meta = sidecar_meta(self.drone_id, capture_id, shot, camera=self.model, ground=ground,
                            report=report)
        try:
            await loop.run_in_executor(
                self._executor, self.store.save, mission_id, capture_id, frame, meta,
                exposure.original)
        except OSError as exc:
            self._log.error("capture_not_saved", capture_id=capture_id, error=str(exc))
        scores = tuple(sorted((k, float(v)) for k, v in report.scores.items()))
        self._log.info("capture_scored", waypoint=shot.waypoint_id, capture_id=capture_id,
                       shot=shot.shot, ok=report.ok, reasons=report.reasons)
        if not report.ok and self.thumbnails is not None:
            await self.thumbnails.send(mission_id, capture_id, shot, frame, report.reasons)
        if report.ok:
            return CaptureOutcome(InspectionFact(
                shot.waypoint_id, self.drone_id, capture_id, shot.at, scores), report, ground)
        return CaptureOutcome(RejectionFact(
            shot.waypoint_id, self.drone_id, capture_id, shot.at, tuple(report.reasons)
        ), report, ground)
