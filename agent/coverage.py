"""A coverage mission's passes as geometry, sans-IO: the passes of the spec rebuilt in the
plan's local frame (the frame `pvswarm plan` laid them in, so every drone computes the same
cells), where each planned capture is, and which capture cells a set of frame footprints
covers (`survey.passes.Pass.cells`: each capture answers for its stretch of the pass times
the pass's band; a cell counts as covered when it lies inside the union of the accepted
frames' footprints). Cell sets travel as inclusive index ranges (`CoverageFact`).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
import shapely
from msgspec import UnsetType
from numpy.typing import NDArray

from agent.kb.facts import CameraSpec, CellRange, CoverageSpec, MissionSpec
from survey.camera import CameraModel
from survey.geo import EnuFrame
from survey.passes import Pass

COVER_TOLERANCE_M = 0.01
"""A cell counts as covered when it lies inside the footprints shrunk by nothing more than
this: a centimetre of floating-point slack where a cell's edge meets a footprint's."""
GEOMETRY_CACHE = 4


def camera_model(camera: CameraSpec) -> CameraModel:
    return CameraModel(camera.name, camera.kind, camera.width_px, camera.height_px,
                       camera.pixel_pitch_um, camera.focal_mm, camera.exposure_ms)


class PlanGeometry:
    """The passes of one coverage mission in its plan's ENU frame."""

    def __init__(self, spec: MissionSpec) -> None:
        if isinstance(spec.coverage, UnsetType):
            raise ValueError(f"mission {spec.mission_id} has no passes")
        coverage: CoverageSpec = spec.coverage
        self.frame = EnuFrame(*coverage.origin)
        self.camera = camera_model(coverage.camera)
        self.gsd_cm = coverage.gsd_cm
        starts = {w.id: w for w in spec.waypoints}
        lonlat = [(starts[p.id].lon, starts[p.id].lat) for p in coverage.passes]
        lonlat += [(p.end_lon, p.end_lat) for p in coverage.passes]
        enu = self.frame.to_enu(np.asarray(lonlat, dtype=np.float64).reshape(-1, 2))
        n = len(coverage.passes)
        self.passes: dict[str, Pass] = {}
        for i, p in enumerate(coverage.passes):
            altitude = starts[p.id].alt_m
            assert altitude is not None  # MissionSpec.check
            self.passes[p.id] = Pass(
                p.id, (float(enu[i, 0]), float(enu[i, 1])),
                (float(enu[n + i, 0]), float(enu[n + i, 1])), altitude, p.speed_m_s,
                p.heading_deg, p.capture_spacing_m, p.captures, p.band_m, p.reach_m, ())
        self._cells: dict[str, Any] = {}

    def cells(self, pass_id: str) -> Any:
        """Shapely array of the pass's cells, each shrunk by COVER_TOLERANCE_M (cached)."""
        if pass_id not in self._cells:
            self._cells[pass_id] = shapely.buffer(self.passes[pass_id].cells(),
                                                  -COVER_TOLERANCE_M, join_style="mitre")
        return self._cells[pass_id]

    def capture_points(self, pass_id: str) -> NDArray[np.float64]:
        """(captures, 2) ENU positions of the pass's planned captures."""
        return self.passes[pass_id].capture_points()

    def lat_lon(self, east_north: Sequence[float] | NDArray[np.float64]) -> tuple[float, float]:
        """(lat, lon) of an ENU point of the plan's frame."""
        lon, lat = self.frame.to_lonlat(np.asarray(east_north, dtype=np.float64))[0]
        return float(lat), float(lon)

    def enu(self, lat: float, lon: float) -> NDArray[np.float64]:
        """(east, north) of a position in the plan's frame."""
        point: NDArray[np.float64] = self.frame.to_enu(np.array([[lon, lat]]))[0]
        return point

    def covered(self, pass_id: str, footprints: Sequence[Any],
                among: Iterable[int] | None = None) -> list[int]:
        """The cells of the pass (of `among`, default all) inside the union of `footprints`
        (ENU polygons of the plan's frame), in order."""
        if not footprints:
            return []
        cells = self.cells(pass_id)
        indices = np.arange(len(cells)) if among is None else np.fromiter(among, dtype=np.int64)
        if len(indices) == 0:
            return []
        union = shapely.union_all(np.asarray(footprints, dtype=object))
        inside = shapely.covers(union, cells[indices])
        return [int(k) for k in indices[inside]]


_CACHE: dict[str, PlanGeometry] = {}


def plan_geometry(spec: MissionSpec) -> PlanGeometry:
    """The mission's pass geometry, built once per mission (its id is a digest of it)."""
    geometry = _CACHE.get(spec.mission_id)
    if geometry is None:
        if len(_CACHE) >= GEOMETRY_CACHE:
            _CACHE.pop(next(iter(_CACHE)))
        geometry = _CACHE[spec.mission_id] = PlanGeometry(spec)
    return geometry


def to_ranges(indices: Iterable[int]) -> tuple[CellRange, ...]:
    """Sorted indices as inclusive (first, last) ranges."""
    out: list[CellRange] = []
    for k in sorted(set(indices)):
        if out and out[-1][1] == k - 1:
            out[-1] = (out[-1][0], k)
        else:
            out.append((k, k))
    return tuple(out)


def from_ranges(ranges: Iterable[CellRange]) -> set[int]:
    return {k for first, last in ranges for k in range(first, last + 1)}
