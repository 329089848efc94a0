"""Ground footprints of frames as shapely polygons: of a pass's planned captures, of any
camera pose (through `survey.projection.footprint`), and as the closed [lon, lat] rings a
capture's sidecar and the report carry."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import shapely

from survey.camera import CameraModel
from survey.geo import EnuFrame
from survey.passes import Pass
from survey.projection import Pose, footprint

LONLAT_DECIMALS = 8
"""Decimals written for footprint and plan coordinates: about a millimetre."""


def pose_footprint(camera: CameraModel, pose: Pose) -> Any:
    """The ground polygon (ENU) a frame at `pose` sees; ValueError if it sees the horizon."""
    return shapely.Polygon(footprint(camera, pose))


def pass_footprints(camera: CameraModel, planned: Pass) -> Any:
    """Shapely array of the planned captures' footprints (nadir, at the pass's heading)."""
    offsets = footprint(camera, Pose(0.0, 0.0, planned.altitude_m, planned.heading_deg))
    centres = planned.capture_points()
    return shapely.polygons(centres[:, None, :] + offsets[None, :, :])


def plan_footprints(camera: CameraModel, passes: Sequence[Pass]) -> Any:
    """Every planned capture's footprint, pass after pass."""
    arrays = [pass_footprints(camera, p) for p in passes]
    return np.concatenate(arrays) if arrays else np.array([], dtype=object)


def ring_lonlat(frame: EnuFrame, polygon: Any) -> list[list[float]]:
    """A polygon's exterior (ENU) as a closed GeoJSON ring of [lon, lat]."""
    coords = frame.to_lonlat(np.asarray(polygon.exterior.coords))
    return [[round(float(lon), LONLAT_DECIMALS), round(float(lat), LONLAT_DECIMALS)]
            for lon, lat in coords]


def polygon_from_ring(frame: EnuFrame, ring: Any) -> Any:
    """An ENU polygon from a [lon, lat] ring (a sidecar's `footprint`); ValueError when the
    ring is not a list of at least three finite positions."""
    if not isinstance(ring, list) or len(ring) < 3:
        raise ValueError("a footprint ring needs at least 3 [lon, lat] positions")
    points = []
    for position in ring:
        if (not isinstance(position, list | tuple) or len(position) < 2
                or not all(isinstance(v, int | float) and not isinstance(v, bool)
                           and math.isfinite(v) for v in position[:2])):
            raise ValueError(f"footprint position {position!r} is not [lon, lat]")
        points.append((float(position[0]), float(position[1])))
    polygon = shapely.Polygon(frame.to_enu(np.asarray(points)))
    if not polygon.is_valid or polygon.area <= 0.0:
        raise ValueError("the footprint ring is not a simple polygon")
    return polygon
