"""Checks of one table's geometry as written in a plant file (GeoJSON-style nested lists of
[lon, lat(, height)] positions): the structure, closed rings, WGS84 ranges, vertex counts
and simple, valid polygons. Each check raises GeometryProblem with the reason in words a
plant engineer can act on."""

from __future__ import annotations

import math
import re
from typing import Any

import shapely

from survey.limits import MAX_VERTICES_PER_FEATURE

MIN_RING_POSITIONS = 4
_REASON_AT = re.compile(r"^(.*?)\[(-?[\d.eE+-]+) (-?[\d.eE+-]+)\]$")


class GeometryProblem(ValueError):
    """Why a table's geometry cannot be used."""


def _position(value: Any, ring: str, k: int) -> tuple[float, float]:
    if not isinstance(value, list | tuple) or len(value) not in (2, 3):
        raise GeometryProblem(f"{ring} position {k} is not [lon, lat] or [lon, lat, height]")
    numbers = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise GeometryProblem(f"{ring} position {k} holds {v!r}, not a finite number")
        numbers.append(float(v))
    lon, lat = numbers[0], numbers[1]
    if not (-180.0 <= lon <= 180.0 and -90.0 <= lat <= 90.0):
        raise GeometryProblem(
            f"{ring} position {k} ({lon:g}, {lat:g}) is not WGS84 lon/lat (projected "
            "coordinates? export the layout in EPSG:4326, longitude first)")
    return lon, lat


def _ring(value: Any, name: str) -> list[tuple[float, float]]:
    if not isinstance(value, list):
        raise GeometryProblem(f"{name} is not a list of positions")
    if len(value) == 0:
        raise GeometryProblem(f"{name} is empty")
    points = [_position(p, name, k) for k, p in enumerate(value)]
    if points[0] != points[-1]:
        raise GeometryProblem(f"{name} is not closed (its last position must repeat the first)")
    if len(points) < MIN_RING_POSITIONS:
        raise GeometryProblem(f"{name} has {len(points)} positions; a closed ring needs at "
                              f"least {MIN_RING_POSITIONS}")
    return points


def count_positions(coordinates: Any) -> int:
    """Positions in nested coordinate lists, counted before any geometry is built."""
    count = 0
    stack = [coordinates]
    while stack:
        node = stack.pop()
        if isinstance(node, list) and node and isinstance(node[0], list):
            stack.extend(node)
        else:
            count += 1
    return count


def _rings(coordinates: Any, part: str) -> Any:
    if not isinstance(coordinates, list) or len(coordinates) == 0:
        raise GeometryProblem(f"{part}has no rings (empty geometry)")
    shell = _ring(coordinates[0], f"{part}outer ring")
    holes = [_ring(r, f"{part}hole {h + 1}") for h, r in enumerate(coordinates[1:])]
    return shapely.Polygon(shell, holes)


def _explain(geometry: Any) -> str:
    reason = str(shapely.is_valid_reason(geometry))
    match = _REASON_AT.match(reason)
    if not match:
        return reason.lower()
    what, lon, lat = match.groups()
    words = {"Self-intersection": "self-intersecting",
             "Ring Self-intersection": "a ring touches itself",
             "Hole lies outside shell": "a hole lies outside the outer ring",
             "Interior is disconnected": "holes cut the polygon apart",
             "Nested holes": "a hole lies inside another hole",
             "Nested shells": "one part lies inside another",
             "Too few points in geometry component": "a ring has repeated positions only",
             }.get(what, what.lower())
    return f"{words} near lon {float(lon):.7f}, lat {float(lat):.7f}"


def table_geometry(kind: Any, coordinates: Any) -> Any:
    """A valid shapely Polygon or MultiPolygon in (lon, lat) from a GeoJSON-style geometry."""
    if kind not in ("Polygon", "MultiPolygon"):
        raise GeometryProblem(f"a {kind} is not a table (Polygon or MultiPolygon expected)")
    positions = count_positions(coordinates)
    if positions > MAX_VERTICES_PER_FEATURE:
        raise GeometryProblem(f"{positions} positions, more than the "
                              f"{MAX_VERTICES_PER_FEATURE} one table may have")
    if kind == "Polygon":
        geometry = _rings(coordinates, "")
    else:
        if not isinstance(coordinates, list) or len(coordinates) == 0:
            raise GeometryProblem("MultiPolygon has no parts (empty geometry)")
        geometry = shapely.MultiPolygon(
            [_rings(part, f"part {i + 1} ") for i, part in enumerate(coordinates)])
    if not geometry.is_valid:
        raise GeometryProblem(_explain(geometry))
    if geometry.is_empty or geometry.area == 0.0:
        raise GeometryProblem("the polygon has no area")
    return geometry
