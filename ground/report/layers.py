"""The report's map layers, built once and written both as GeoJSON and as KML: every
frame's footprint (accepted or rejected with its reasons), each drone's route through its
captures, and, with a coverage plan, the uncovered ground and the stretches to re-fly.
Geometries are shapely, in (lon, lat)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any, Literal

import shapely
from shapely.geometry import mapping

from ground.report.captures import Capture
from ground.report.coverage import CoverageResult
from survey.footprints import LONLAT_DECIMALS

Style = Literal["accepted", "rejected", "route", "capture", "gap", "refly"]


@dataclass(frozen=True)
class Feature:
    name: str
    geometry: Any
    style: Style
    properties: dict[str, Any]


def iso_utc(at: float) -> str:
    """An epoch time as ISO 8601 UTC with milliseconds."""
    return datetime.fromtimestamp(at, UTC).isoformat(timespec="milliseconds")


def _capture_properties(capture: Capture) -> dict[str, Any]:
    s = capture.sidecar
    return {
        "capture_id": s.capture_id, "drone_id": s.drone_id, "mission_id": s.mission_id,
        "waypoint_id": s.waypoint_id, "shot": s.shot, "at": iso_utc(s.at),
        "status": "accepted" if s.ok else "rejected", "reasons": list(s.reasons),
        "gsd_cm": s.gsd_cm, "file": s.file, "frame_present": capture.usable,
    }


def footprint_features(captures: Sequence[Capture]) -> list[Feature]:
    """One polygon per frame that has a footprint."""
    features = []
    for capture in captures:
        s = capture.sidecar
        if s.footprint is None:
            continue
        features.append(Feature(s.capture_id, shapely.Polygon(s.footprint),
                                "accepted" if s.ok else "rejected", _capture_properties(capture)))
    return features


def route_features(by_drone: dict[str, list[Capture]]) -> list[Feature]:
    """Per drone, the line through its capture positions in capture order, and a point at
    each capture (frames without a footprint are found here too)."""
    features = []
    for drone_id, captures in sorted(by_drone.items()):
        points = [(c.sidecar.lon, c.sidecar.lat) for c in captures]
        if len(points) >= 2:
            features.append(Feature(f"{drone_id} route", shapely.LineString(points), "route", {
                "drone_id": drone_id, "captures": len(points),
                "first_at": iso_utc(captures[0].sidecar.at),
                "last_at": iso_utc(captures[-1].sidecar.at)}))
        for capture in captures:
            properties = {**_capture_properties(capture),
                          "rel_alt_m": capture.sidecar.rel_alt_m,
                          "footprint_known": capture.sidecar.footprint is not None}
            features.append(Feature(capture.sidecar.capture_id,
                                    shapely.Point(capture.sidecar.lon, capture.sidecar.lat),
                                    "capture", properties))
    return features


def gap_features(result: CoverageResult) -> list[Feature]:
    """The uncovered part of each target, and each re-fly stretch as a line."""
    features = [Feature(f"gap {target}", part, "gap", {"target": target,
                                                       "uncovered_m2": round(
                                                           result.coverage.uncovered[target].area,
                                                           4)})
                for target, part in sorted(result.uncovered_lonlat().items())]
    for stretch in result.refly_lonlat():
        line = shapely.LineString([stretch["start"], stretch["end"]]) \
            if stretch["start"] != stretch["end"] else shapely.Point(stretch["start"])
        features.append(Feature(stretch["id"], line, "refly", stretch))
    return features


def _rounded(geometry: Any) -> Any:
    return shapely.set_precision(geometry, 10.0 ** -LONLAT_DECIMALS, mode="pointwise")


def to_geojson(features: Sequence[Feature]) -> dict[str, Any]:
    """A GeoJSON FeatureCollection (RFC 7946, [lon, lat])."""
    return {"type": "FeatureCollection", "features": [
        {"type": "Feature", "id": f.name, "geometry": mapping(_rounded(f.geometry)),
         "properties": {"style": f.style, **f.properties}} for f in features]}
