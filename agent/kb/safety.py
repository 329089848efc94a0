"""A mission's safety volumes: the geofence (inclusion and exclusion polygons and circles) and
the rally points every drone uploads to its autopilot before it flies the mission.

They travel in the mission spec (`MissionSpec.safety`), in the form PX4 stores them: a
fence is at most `MAX_FENCE_ITEMS` mission items (one per polygon vertex, one per circle),
rally points at most `MAX_RALLY_POINTS` (PX4's dataman sizes; PX4 refuses a larger upload).
Positions are WGS84 degrees; a rally point's altitude is metres above home. Like PX4, the
fence is two-dimensional: a point is inside when it lies in at least one inclusion area (if
there is one) and in no exclusion area.
"""

from __future__ import annotations

import math
from typing import Annotated

import msgspec
import pymap3d
import shapely

Latitude = Annotated[float, msgspec.Meta(ge=-90.0, le=90.0)]
Longitude = Annotated[float, msgspec.Meta(ge=-180.0, le=180.0)]
MAX_FENCE_ITEMS = 63
"""PX4 keeps 64 fence records, one of them its bookkeeping."""
MAX_RALLY_POINTS = 7
"""PX4 keeps 8 safe-point records, one of them its bookkeeping."""
MIN_POLYGON_VERTICES = 3
MAX_FENCE_RADIUS_M = 100_000.0
MAX_RALLY_ALTITUDE_M = 120.0
"""A rally point is flown to like any point of the mission: under the same ceiling."""


class _Part(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    pass


class FencePolygon(_Part, frozen=True, array_like=True):
    """A fence polygon: (lat, lon) vertices in order, the ring closed implicitly."""

    inclusion: bool
    vertices: Annotated[tuple[tuple[Latitude, Longitude], ...],
                        msgspec.Meta(min_length=MIN_POLYGON_VERTICES,
                                     max_length=MAX_FENCE_ITEMS)]

    def contains(self, lat: float, lon: float) -> bool:
        ring = shapely.Polygon([(v[1], v[0]) for v in self.vertices])
        return bool(ring.covers(shapely.Point(lon, lat)))


class FenceCircle(_Part, frozen=True, array_like=True):
    inclusion: bool
    lat: Latitude
    lon: Longitude
    radius_m: Annotated[float, msgspec.Meta(gt=0.0, le=MAX_FENCE_RADIUS_M)]

    def contains(self, lat: float, lon: float) -> bool:
        e, n, _ = pymap3d.geodetic2enu(lat, lon, 0.0, self.lat, self.lon, 0.0)
        return math.hypot(float(e), float(n)) <= self.radius_m


class RallyPoint(_Part, frozen=True, array_like=True):
    """Where a return may end instead of home (PX4 returns to the nearest); metres above home."""

    lat: Latitude
    lon: Longitude
    alt_m: Annotated[float, msgspec.Meta(gt=0.0, le=MAX_RALLY_ALTITUDE_M)]


FenceArea = FencePolygon | FenceCircle


class SafetyVolumes(_Part, frozen=True):
    """The geofence and the rally points of a mission (see the module docstring)."""

    polygons: tuple[FencePolygon, ...] = ()
    circles: tuple[FenceCircle, ...] = ()
    rally: tuple[RallyPoint, ...] = ()

    @property
    def has_fence(self) -> bool:
        return bool(self.polygons or self.circles)

    @property
    def fence_items(self) -> int:
        """How many mission items the fence takes on the autopilot."""
        return sum(len(p.vertices) for p in self.polygons) + len(self.circles)

    def areas(self) -> tuple[FenceArea, ...]:
        return (*self.polygons, *self.circles)

    def outside(self, lat: float, lon: float) -> str:
        """Why (lat, lon) is outside the fence ('' when it is inside, or there is none)."""
        inclusions = [a for a in self.areas() if a.inclusion]
        if inclusions and not any(a.contains(lat, lon) for a in inclusions):
            return "outside the geofence's inclusion area"
        if any(a.contains(lat, lon) for a in self.areas() if not a.inclusion):
            return "inside a geofence exclusion area"
        return ""

    def check(self) -> None:
        """Raise ValueError for volumes a PX4 would refuse or that cannot be a fence."""
        if self.fence_items > MAX_FENCE_ITEMS:
            raise ValueError(f"the geofence takes {self.fence_items} items (vertices and "
                             f"circles); PX4 stores at most {MAX_FENCE_ITEMS}")
        if len(self.rally) > MAX_RALLY_POINTS:
            raise ValueError(f"{len(self.rally)} rally points; PX4 stores at most "
                             f"{MAX_RALLY_POINTS}")
        for k, polygon in enumerate(self.polygons):
            ring = shapely.Polygon([(v[1], v[0]) for v in polygon.vertices])
            if not ring.is_valid or ring.area == 0.0:
                raise ValueError(f"geofence polygon {k}: its edges cross or it has no area")
