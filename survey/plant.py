"""A plant: its PV tables (or arrays) as target polygons, read from a decoded GeoJSON
FeatureCollection or from KML placemarks (`survey.kml`), each checked by
`survey.validate`. One bad feature refuses the whole plant (PlantError names it and says
why): nothing is planned partially."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely

from survey.geo import EnuFrame, frame_for
from survey.limits import (
    MAX_FEATURES,
    MAX_ID_CHARS,
    MAX_PLANT_EXTENT_M,
    MAX_TABLE_AREA_M2,
    MAX_VERTICES_TOTAL,
    MIN_TABLE_AREA_M2,
)
from survey.validate import GeometryProblem, count_positions, table_geometry

MAX_PROBLEMS_LISTED = 20
WGS84_CRS_NAMES = frozenset({
    "urn:ogc:def:crs:OGC:1.3:CRS84", "urn:ogc:def:crs:OGC::CRS84", "EPSG:4326",
    "urn:ogc:def:crs:EPSG::4326", "urn:ogc:def:crs:EPSG:4326",
})
ORIGIN_DECIMALS = 7


class PlantError(ValueError):
    """A plant that cannot be planned: every problem found (up to a bound), the first named
    in the message."""

    def __init__(self, problems: Sequence[str]) -> None:
        self.problems = tuple(problems)
        more = len(self.problems) - 1
        suffix = f" (and {more} more problem{'s' if more > 1 else ''})" if more else ""
        super().__init__(f"{self.problems[0]}{suffix}")


@dataclass(frozen=True)
class Target:
    """One table or array that must be imaged: its id and polygon in (lon, lat) and in the
    plant frame's metres."""

    id: str
    lonlat: Any
    enu: Any

    @property
    def area_m2(self) -> float:
        return float(self.enu.area)


@dataclass(frozen=True)
class Plant:
    """The targets of a plant, all in one local ground frame."""

    frame: EnuFrame
    targets: tuple[Target, ...]

    @property
    def area_m2(self) -> float:
        return sum(t.area_m2 for t in self.targets)


@dataclass(frozen=True)
class RawFeature:
    """One feature as found in the file, before its geometry is checked."""

    where: str
    ident: str | None
    kind: Any = None
    coordinates: Any = None
    problem: str | None = None


def ident_of(value: Any) -> str | None:
    """A feature id as text, or None when the value cannot be one."""
    if isinstance(value, bool) or not isinstance(value, str | int):
        return None
    text = str(value).strip()
    return text if 0 < len(text) <= MAX_ID_CHARS else None


def check_crs(doc: dict[str, Any]) -> None:
    """Refuse a GeoJSON (2008) `crs` member that names anything but WGS84 lon/lat."""
    crs = doc.get("crs")
    if crs is None:
        return
    name = crs.get("properties", {}).get("name") if isinstance(crs, dict) else None
    if not isinstance(name, str) or name not in WGS84_CRS_NAMES:
        raise PlantError([f"crs {name!r} is not WGS84 lon/lat: export the layout in "
                          "EPSG:4326 (RFC 7946 GeoJSON)"])


def geojson_features(doc: Any) -> list[RawFeature]:
    """The features of a decoded GeoJSON FeatureCollection (or single Feature)."""
    if isinstance(doc, dict) and doc.get("type") == "Feature":
        features: Any = [doc]
    elif isinstance(doc, dict) and doc.get("type") == "FeatureCollection":
        check_crs(doc)
        features = doc.get("features")
        if not isinstance(features, list):
            raise PlantError(["the FeatureCollection has no 'features' list"])
    else:
        raise PlantError(["not a GeoJSON FeatureCollection or Feature"])
    if len(features) > MAX_FEATURES:
        raise PlantError([f"{len(features)} features, more than the {MAX_FEATURES} a plant "
                          "may have"])
    raw: list[RawFeature] = []
    for index, feature in enumerate(features):
        where = f"feature {index}"
        if not isinstance(feature, dict) or feature.get("type") != "Feature":
            raw.append(RawFeature(where, None, problem="not a GeoJSON Feature"))
            continue
        props = feature.get("properties")
        props = props if isinstance(props, dict) else {}
        value = feature.get("id", props.get("id"))
        ident = ident_of(value)
        if value is not None:
            where = f"feature {index} ({str(value)[:MAX_ID_CHARS]})"
            if ident is None:
                raw.append(RawFeature(where, None, problem=f"id {value!r} is not 1-"
                                                                   f"{MAX_ID_CHARS} characters"))
                continue
        geometry = feature.get("geometry")
        if not isinstance(geometry, dict):
            raw.append(RawFeature(where, ident, problem="has no geometry"))
            continue
        raw.append(RawFeature(where, ident, geometry.get("type"), geometry.get("coordinates")))
    return raw


def plant_from_features(features: Iterable[RawFeature]) -> Plant:
    """Check every feature and build the plant, or raise PlantError with all the problems."""
    problems: list[str] = []
    checked: list[tuple[str, str, Any]] = []
    seen: dict[str, str] = {}
    total = 0
    for number, feature in enumerate(features, start=1):
        if len(problems) >= MAX_PROBLEMS_LISTED:
            break
        if feature.problem is not None:
            problems.append(f"{feature.where}: {feature.problem}")
            continue
        total += count_positions(feature.coordinates)
        if total > MAX_VERTICES_TOTAL:
            problems.append(f"more than {MAX_VERTICES_TOTAL} positions in the plant")
            break
        try:
            geometry = table_geometry(feature.kind, feature.coordinates)
        except GeometryProblem as exc:
            problems.append(f"{feature.where}: {exc}")
            continue
        ident = feature.ident if feature.ident is not None else f"table-{number}"
        if ident in seen:
            problems.append(f"{feature.where}: id {ident!r} is also that of {seen[ident]}")
            continue
        seen[ident] = feature.where
        checked.append((ident, feature.where, geometry))
    if not problems and not checked:
        problems.append("no tables in the plant (no Polygon or MultiPolygon features)")
    if problems:
        raise PlantError(problems)
    return _in_frame(checked)


def _in_frame(checked: list[tuple[str, str, Any]]) -> Plant:
    bounds = shapely.total_bounds([g for _, _, g in checked])
    raw_frame = frame_for(tuple(float(b) for b in bounds))  # type: ignore[arg-type]
    frame = EnuFrame(round(raw_frame.origin[0], ORIGIN_DECIMALS),
                     round(raw_frame.origin[1], ORIGIN_DECIMALS))
    corners = frame.to_enu([[bounds[0], bounds[1]], [bounds[2], bounds[3]]])
    extent = float(((corners[1] - corners[0]) ** 2).sum() ** 0.5)
    if extent > MAX_PLANT_EXTENT_M:
        raise PlantError([f"the tables spread over {extent / 1000:.1f} km, more than the "
                          f"{MAX_PLANT_EXTENT_M / 1000:g} km one plan may span"])
    problems: list[str] = []
    targets: list[Target] = []
    in_metres = frame.geometry_to_enu(np.array([g for _, _, g in checked], dtype=object))
    for (ident, where, geometry), enu in zip(checked, in_metres, strict=True):
        area = float(enu.area)
        if area < MIN_TABLE_AREA_M2:
            problems.append(f"{where}: {area:.3g} m² is too small for a table (at least "
                            f"{MIN_TABLE_AREA_M2:g} m²)")
        elif area > MAX_TABLE_AREA_M2:
            problems.append(f"{where}: {area / 10_000:.1f} ha is too large for one table or "
                            f"array (at most {MAX_TABLE_AREA_M2 / 10_000:g} ha)")
        else:
            targets.append(Target(ident, geometry, enu))
    if problems:
        raise PlantError(problems[:MAX_PROBLEMS_LISTED])
    return Plant(frame, tuple(targets))


def plant_from_geojson(doc: Any) -> Plant:
    """The plant of a decoded GeoJSON document."""
    return plant_from_features(geojson_features(doc))
