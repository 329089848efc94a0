"""Captures written the way a drone writes them (the capture store: geotagged frame plus
sidecar), for each planned capture of a coverage plan, and sidecars written by hand."""

from __future__ import annotations

from collections.abc import Collection
from pathlib import Path
from typing import Any

import numpy as np

from agent.capture.store import CaptureStore
from survey.camera import CameraModel
from survey.footprints import pass_footprints, ring_lonlat
from survey.planner import CoveragePlan

MISSION = "m-test"
START_AT = 1_780_300_000.0
SHOT_INTERVAL_S = 1.5
HOME_AMSL_M = 48.0
FRAME_SHAPE = (26, 32)
"""Small frames: the pixels do not matter to the report, their metadata does."""


def camera_doc(camera: CameraModel) -> dict[str, Any]:
    return {"name": camera.name, "kind": camera.kind, "width_px": camera.width_px,
            "height_px": camera.height_px, "pixel_pitch_um": camera.pixel_pitch_um,
            "focal_mm": camera.focal_mm, "make": "Acme", "model": "IR-640"}


def sidecar_doc(**overrides: Any) -> dict[str, Any]:
    """A complete, valid sidecar (a nadir thermal frame near Zurich)."""
    lon, lat = 8.5417, 47.3769
    d = 0.0001
    doc: dict[str, Any] = {
        "capture_id": "d1-P1-0001", "drone_id": "d1", "mission_id": MISSION,
        "waypoint_id": "P1", "shot": 0, "at": START_AT, "lat": lat, "lon": lon,
        "rel_alt_m": 32.5, "abs_alt_m": 32.5 + HOME_AMSL_M,
        "flight_yaw_deg": 90.0, "flight_pitch_deg": 0.0, "flight_roll_deg": 0.0,
        "gimbal_pitch_deg": -90.0, "gimbal_roll_deg": 0.0, "gimbal_yaw_deg": 90.0,
        "pose_source": "camera",
        "camera": {"name": "thermal-640", "kind": "thermal", "width_px": 640,
                   "height_px": 512, "pixel_pitch_um": 12.0, "focal_mm": 13.0,
                   "make": "Acme", "model": "IR-640"},
        "footprint": [[lon - d, lat - d], [lon + d, lat - d], [lon + d, lat + d],
                      [lon - d, lat + d], [lon - d, lat - d]],
        "gsd_cm": 3.0, "ok": True, "reasons": [], "scores": {"blur": 0.9},
        "file": "d1-P1-0001.tiff",
    }
    doc.update(overrides)
    return doc


def frame_for(kind: str, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    if kind == "thermal":
        return rng.integers(20_000, 40_000, size=FRAME_SHAPE, dtype=np.uint16)
    return rng.integers(0, 256, size=(*FRAME_SHAPE, 3), dtype=np.uint8)


def fly_plan(plan: CoveragePlan, root: Path, *, drones: int = 2,
             rejected: Collection[str] = (), kind: str | None = None) -> list[dict[str, Any]]:
    """Store one capture per planned capture of `plan` under `root/<drone>/` (passes dealt
    to the drones in turn), rejected when its id is in `rejected`; returns the sidecars'
    meta in capture order."""
    camera = plan.camera
    stores = {f"d{i + 1}": CaptureStore(root / f"d{i + 1}") for i in range(drones)}
    metas = []
    at = START_AT
    for n, planned in enumerate(plan.passes):
        drone = f"d{n % drones + 1}"
        centres = plan.frame.to_lonlat(planned.capture_points())
        prints = pass_footprints(camera, planned)
        for k, ((lon, lat), polygon) in enumerate(zip(centres, prints, strict=True)):
            capture_id = f"{drone}-{planned.id}-{k:03d}"
            ok = capture_id not in rejected
            meta = {
                "capture_id": capture_id, "drone_id": drone, "waypoint_id": planned.id,
                "shot": k, "at": at, "lat": float(lat), "lon": float(lon),
                "rel_alt_m": planned.altitude_m, "abs_alt_m": planned.altitude_m + HOME_AMSL_M,
                "flight_yaw_deg": planned.heading_deg, "flight_pitch_deg": 0.0,
                "flight_roll_deg": 0.0, "gimbal_pitch_deg": -90.0, "gimbal_roll_deg": 0.0,
                "gimbal_yaw_deg": planned.heading_deg, "pose_source": "camera",
                "camera": {**camera_doc(camera), "kind": kind or camera.kind},
                "footprint": ring_lonlat(plan.frame, polygon),
                "gsd_cm": round(camera.gsd_m(planned.altitude_m) * 100, 4),
                "ok": ok, "reasons": [] if ok else ["blur: 0.12 < 0.30"],
                "scores": {"blur": 0.9 if ok else 0.12}, "kind": kind or camera.kind,
            }
            stores[drone].save(MISSION, capture_id, frame_for(kind or camera.kind, len(metas)),
                               meta)
            metas.append(meta)
            at += SHOT_INTERVAL_S
    return metas
