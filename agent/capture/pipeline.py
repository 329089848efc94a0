"""One capture at a waypoint: grab a frame, score it, store it, and state the outcome as a fact.

Rendering, scoring and writing run in the capture executor (OpenCV releases the
GIL), so the event loop keeps flying the drone and talking to peers meanwhile.
"""

from __future__ import annotations

import asyncio
import secrets
import time
from concurrent.futures import Executor
from dataclasses import dataclass

import structlog

import quality
from agent.capture.sources import Camera, CameraError, Shot
from agent.capture.store import CaptureStore
from agent.capture.thumbnail import RejectThumbnails
from agent.kb.facts import InspectionFact, RejectionFact

log = structlog.get_logger(__name__)


@dataclass(frozen=True)
class CaptureOutcome:
    fact: InspectionFact | RejectionFact
    report: quality.QualityReport | None

    @property
    def ok(self) -> bool:
        return isinstance(self.fact, InspectionFact)


class CapturePipeline:
    def __init__(self, drone_id: str, camera: Camera, store: CaptureStore,
                 thresholds: quality.Thresholds, executor: Executor, *,
                 thumbnails: RejectThumbnails | None = None) -> None:
        self.drone_id = drone_id
        self.thumbnails = thumbnails
        self.camera = camera
        self.store = store
        self.thresholds = thresholds
        self._executor = executor
        self._log = log.bind(drone_id=drone_id)

    async def capture(self, mission_id: str, shot: Shot) -> CaptureOutcome:
        capture_id = f"{self.drone_id}-{shot.waypoint_id}-{secrets.token_hex(4)}"
        try:
            frame = await self.camera.grab(shot)
        except CameraError as exc:
            self._log.warning("capture_failed", waypoint=shot.waypoint_id, error=str(exc))
            return CaptureOutcome(RejectionFact(
                shot.waypoint_id, self.drone_id, capture_id, time.time(), (f"camera: {exc}",)
            ), None)
        loop = asyncio.get_running_loop()
        kind = self.camera.kind
        try:
            report = await loop.run_in_executor(
                self._executor, quality.assess, frame, kind, self.thresholds
            )
        except ValueError as exc:
            report = quality.QualityReport(ok=False, kind=kind, reasons=[f"unusable frame: {exc}"])
        meta = {
            "capture_id": capture_id, "drone_id": self.drone_id, "waypoint_id": shot.waypoint_id,
            "lat": shot.lat, "lon": shot.lon, "rel_alt_m": shot.rel_alt_m, "at": shot.at,
            **report.to_dict(),
        }
        try:
            await loop.run_in_executor(
                self._executor, self.store.save, mission_id, capture_id, frame, meta
            )
        except OSError as exc:
            self._log.error("capture_not_saved", capture_id=capture_id, error=str(exc))
        scores = tuple(sorted((k, float(v)) for k, v in report.scores.items()))
        self._log.info("capture_scored", waypoint=shot.waypoint_id, capture_id=capture_id,
                       ok=report.ok, reasons=report.reasons)
        if not report.ok and self.thumbnails is not None:
            await self.thumbnails.send(mission_id, capture_id, shot, frame, report.reasons)
        if report.ok:
            return CaptureOutcome(
                InspectionFact(shot.waypoint_id, self.drone_id, capture_id, shot.at, scores), report
            )
        return CaptureOutcome(RejectionFact(
            shot.waypoint_id, self.drone_id, capture_id, shot.at, tuple(report.reasons)
        ), report)
