"""The geofence PX4 enforces: the uploaded fence plan (MAV_MISSION_TYPE_FENCE) as inclusion
and exclusion polygons and circles, plus GF_MAX_HOR_DIST / GF_MAX_VER_DIST from home (pure).

A position is inside the fence when it is inside at least one inclusion area (if the plan
has any), outside every exclusion area, and within the distance limits. Like PX4 the fence
is two-dimensional: the altitude of fence items is ignored. A polygon is sent as N items of
the same command, each carrying N in param1; a circle is one item with its radius in
param1 (MAVSDK's geofence plugin and QGroundControl send them so).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mavlink_sim import geo
from mavlink_sim.dialect import mavlink
from mavlink_sim.mission import MIN_POLYGON_VERTICES, MissionItem

M = mavlink
POLYGON_COMMANDS = {
    M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION: True,
    M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION: False,
}
CIRCLE_COMMANDS = {
    M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION: True,
    M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION: False,
}


@dataclass(frozen=True)
class Polygon:
    inclusion: bool
    vertices: tuple[tuple[float, float], ...]  # (lat, lon) degrees

    def contains(self, lat: float, lon: float) -> bool:
        """Even-odd ray casting (in degrees: the test is unchanged by scaling an axis)."""
        inside = False
        pts = self.vertices
        j = len(pts) - 1
        for i in range(len(pts)):
            (lat_i, lon_i), (lat_j, lon_j) = pts[i], pts[j]
            if (lat_i > lat) != (lat_j > lat):
                cross = lon_i + (lat - lat_i) * (lon_j - lon_i) / (lat_j - lat_i)
                if lon < cross:
                    inside = not inside
            j = i
        return inside


@dataclass(frozen=True)
class Circle:
    inclusion: bool
    lat: float
    lon: float
    radius_m: float

    def contains(self, lat: float, lon: float) -> bool:
        return geo.distance_m(self.lat, self.lon, lat, lon) <= self.radius_m


Area = Polygon | Circle


def areas_from_items(items: tuple[MissionItem, ...]) -> tuple[Area, ...]:
    """The fence areas of a fence plan; ValueError naming the first malformed item."""
    areas: list[Area] = []
    i = 0
    while i < len(items):
        item = items[i]
        if item.command in POLYGON_COMMANDS:
            count = round(item.param1) if math.isfinite(item.param1) else 0
            group = items[i : i + count]
            if count < MIN_POLYGON_VERTICES or len(group) < count:
                raise ValueError(f"item {item.seq}: polygon of {count} vertices is incomplete")
            if any(v.command != item.command or v.param1 != item.param1 for v in group):
                raise ValueError(f"item {item.seq}: polygon vertices do not agree on the count")
            areas.append(Polygon(POLYGON_COMMANDS[item.command], tuple((v.x, v.y) for v in group)))
            i += count
        elif item.command in CIRCLE_COMMANDS:  # the radius was checked on upload
            areas.append(Circle(CIRCLE_COMMANDS[item.command], item.x, item.y, item.param1))
            i += 1
        else:  # the return point: no area
            i += 1
    return tuple(areas)


class Geofence:
    """The fence areas in force and the distance limits; `breach` says why a point is out."""

    def __init__(self, areas: tuple[Area, ...] = ()) -> None:
        self.areas = areas

    @property
    def empty(self) -> bool:
        return not self.areas

    def breach(
        self,
        lat: float,
        lon: float,
        alt_rel: float,
        *,
        home: tuple[float, float],
        max_hor_m: float,
        max_ver_m: float,
    ) -> str | None:
        """Why (lat, lon, alt_rel) is outside the fence, or None when it is inside."""
        inclusions = [a for a in self.areas if a.inclusion]
        if inclusions and not any(a.contains(lat, lon) for a in inclusions):
            return "outside the inclusion area"
        if any(a.contains(lat, lon) for a in self.areas if not a.inclusion):
            return "inside an exclusion area"
        if max_hor_m > 0 and geo.distance_m(home[0], home[1], lat, lon) > max_hor_m:
            return f"more than {max_hor_m:g} m from home"
        if max_ver_m > 0 and alt_rel > max_ver_m:
            return f"more than {max_ver_m:g} m above home"
        return None
