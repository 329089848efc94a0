"""GeoJSON plans (RFC 7946): inspection points and panel-row lines, and the mission's safety
volumes and home, told apart by `properties.role`.

* no role (or `target`): a Point is one waypoint (id from the feature `id` or
  `properties.id`/`name`, else `wp<n>`); a LineString a panel row, one waypoint per vertex
  (ids `<row>-<k>`, `row` the feature's id).
* `role: "fence"`: a Polygon is a geofence polygon (`inclusion`, default true); a Point with
  `radius_m` a fence circle.
* `role: "rally"`: a Point where a return may end (its altitude as below).
* `role: "home"`: the Point the plan was made from; its third coordinate is the ellipsoid
  height the others are referred to.
* `role: "launch"`: a launch site (`survey.launch_sites`): a Point, an optional `name` and an
  optional `drones` list of the drone ids pinned to it.

Altitudes: `properties.alt_m` is metres above home. A third coordinate is, as RFC 7946 says,
height above the WGS84 ellipsoid: it becomes metres above home by the home Point's own
height, and without one the item is refused, unless the feature says `alt_ref: "home"` (its
third coordinate is then metres above home). Items that cannot be flown (at or below home,
over the ceiling) are noted refused; malformed features raise PlanError.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from agent.kb.facts import Target
from agent.kb.safety import FenceCircle, FencePolygon, RallyPoint, SafetyVolumes
from bounded import clip
from ground.plan_contents import Home, ItemNote, PlanContents
from ground.plan_values import (
    PlanError,
    altitude_problem,
    count,
    ident,
    lat_lon,
    number,
    point,
    where_id,
)
from survey.launch_sites import ROLE_LAUNCH, LaunchSite, LaunchSiteError, site_from_feature
from survey.plant import PlantError, check_crs

ROLE_FENCE, ROLE_RALLY, ROLE_HOME = "fence", "rally", "home"
TARGET_ROLES = (None, "target")
ALT_REF_HOME = "home"


def _features(doc: Any) -> Iterable[tuple[int, dict[str, Any]]]:
    if isinstance(doc, dict) and doc.get("type") == "Feature":
        return [(0, doc)]
    if not isinstance(doc, dict) or doc.get("type") != "FeatureCollection":
        raise PlanError("not a GeoJSON FeatureCollection or Feature")
    try:
        check_crs(doc)
    except PlantError as exc:
        raise PlanError(str(exc)) from None
    features = doc.get("features")
    if not isinstance(features, list):
        raise PlanError("FeatureCollection has no 'features' list")
    return enumerate(features)


class _Reader:
    """One GeoJSON document's contents, feature by feature."""

    def __init__(self) -> None:
        self.targets: list[Target] = []
        self.notes: list[ItemNote] = []
        self.polygons: list[FencePolygon] = []
        self.circles: list[FenceCircle] = []
        self.rally: list[RallyPoint] = []
        self.home: Home | None = None
        self.sites: list[LaunchSite] = []

    def read(self, doc: Any) -> PlanContents:
        entries = []
        for index, feature in _features(doc):
            where = f"feature {index}"
            if not isinstance(feature, dict) or feature.get("type") != "Feature":
                raise PlanError(f"{where}: not a GeoJSON Feature")
            props = feature.get("properties") or {}
            if not isinstance(props, dict):
                raise PlanError(f"{where}: properties must be an object")
            raw_id = feature.get("id", props.get("id", props.get("name")))
            if raw_id is not None:
                where = f"feature {index} ({where_id(raw_id)})"
            geom = feature.get("geometry")
            if not isinstance(geom, dict):
                raise PlanError(f"{where}: has no geometry")
            entries.append((index, where, raw_id, props, geom))
        for _index, where, _raw, props, geom in entries:  # the home first: others refer to it
            if props.get("role") == ROLE_HOME:
                self._home(where, geom)
        for index, where, raw_id, props, geom in entries:
            role = props.get("role")
            if role in TARGET_ROLES:
                self._work(index, where, raw_id, props, geom)
            elif role == ROLE_FENCE:
                self._fence(where, props, geom)
            elif role == ROLE_RALLY:
                self._rally(where, props, geom)
            elif role == ROLE_LAUNCH:
                try:
                    self.sites.append(site_from_feature(
                        {"properties": props, "geometry": geom}, where, len(self.sites)))
                except LaunchSiteError as exc:
                    raise PlanError(str(exc)) from None
            elif role != ROLE_HOME:
                raise PlanError(f"{where}: role {clip(role)} is not one of target, fence, "
                                "rally, home, launch")
        volumes = SafetyVolumes(tuple(self.polygons), tuple(self.circles), tuple(self.rally))
        try:
            volumes.check()
        except ValueError as exc:
            raise PlanError(str(exc)) from None
        return PlanContents(tuple(self.targets), volumes, self.home, tuple(self.notes),
                            launch_sites=tuple(self.sites))

    # -- altitudes -------------------------------------------------------------------------

    def _above_home(self, coords: Any, props: dict[str, Any], where: str
                    ) -> tuple[float, float, float | None, str]:
        """(lat, lon, metres above home or None, why it cannot be flown or '')."""
        if not isinstance(coords, list) or len(coords) not in (2, 3):
            raise PlanError(f"{where}: coordinates {clip(coords)} are not [lon, lat] or "
                            "[lon, lat, height]")
        lat, lon, third = point(coords[1], coords[0], coords[2] if len(coords) == 3 else None,
                                where)
        if props.get("alt_m") is not None:
            alt: float | None = number(props["alt_m"], "alt_m", where)
        elif third is None:
            return lat, lon, None, ""
        elif props.get("alt_ref") == ALT_REF_HOME:
            alt = third
        elif self.home is not None and self.home.alt_m is not None:
            alt = third - self.home.alt_m
        else:
            return lat, lon, None, (
                f"its third coordinate {third:g} is height above the WGS84 ellipsoid (RFC "
                "7946) and the plan has no home to refer it to: add a Point with role "
                "\"home\" and its ellipsoid height, or alt_ref: \"home\" if it is metres "
                "above the take-off point")
        assert alt is not None
        return lat, lon, alt, altitude_problem(alt)

    # -- roles -----------------------------------------------------------------------------

    def _home(self, where: str, geom: dict[str, Any]) -> None:
        coords = geom.get("coordinates")
        if geom.get("type") != "Point" or not isinstance(coords, list) or len(coords) not in (2, 3):
            raise PlanError(f"{where}: the home is a Point [lon, lat, ellipsoid height]")
        if self.home is not None:
            raise PlanError(f"{where}: a second home")
        lat, lon, alt = point(coords[1], coords[0], coords[2] if len(coords) == 3 else None,
                              where)
        self.home = Home(lat, lon, alt)

    def _work(self, index: int, where: str, raw_id: Any, props: dict[str, Any],
              geom: dict[str, Any]) -> None:
        kind, coords = geom.get("type"), geom.get("coordinates")
        if kind == "Point":
            lat, lon, alt, problem = self._above_home(coords, props, where)
            fid = ident(raw_id, where) if raw_id is not None else f"wp{index + 1}"
            self._add(Target(ident(fid, where), lat, lon, alt), where, problem)
        elif kind == "LineString":
            if not isinstance(coords, list) or len(coords) < 2:
                raise PlanError(f"{where}: a LineString needs at least 2 positions")
            row = ident(raw_id, where) if raw_id is not None else f"row{index + 1}"
            for k, position in enumerate(coords):
                vertex = f"{where} vertex {k}"
                lat, lon, alt, problem = self._above_home(position, props, vertex)
                wid = ident(f"{row}-{k}", vertex, "waypoint id <row>-<k>")
                self._add(Target(wid, lat, lon, alt, row=row), vertex, problem)
                count(self.targets, vertex)
        else:
            raise PlanError(f"{where}: geometry {clip(kind)} is not supported (Point or "
                            "LineString; a Polygon with role \"fence\" is a geofence)")
        count(self.targets, where)

    def _add(self, target: Target, where: str, problem: str) -> None:
        if problem:
            self.notes.append(ItemNote(where, "refused", problem))
        else:
            self.targets.append(target)

    def _fence(self, where: str, props: dict[str, Any], geom: dict[str, Any]) -> None:
        inclusion = props.get("inclusion", True)
        if not isinstance(inclusion, bool):
            raise PlanError(f"{where}: inclusion {clip(inclusion)} is not true or false")
        kind, coords = geom.get("type"), geom.get("coordinates")
        if kind == "Point" and isinstance(coords, list) and len(coords) in (2, 3):
            lat, lon = lat_lon(coords[1], coords[0], where)
            radius = number(props.get("radius_m"), "radius_m", where)
            if radius <= 0:
                raise PlanError(f"{where}: radius_m {radius:g} must be positive")
            self.circles.append(FenceCircle(inclusion, lat, lon, radius))
            return
        if kind != "Polygon" or not isinstance(coords, list) or not coords:
            raise PlanError(f"{where}: a fence is a Polygon, or a Point with radius_m")
        if len(coords) > 1:
            raise PlanError(f"{where}: a fence polygon with holes: give each hole as a fence "
                            "polygon with inclusion: false")
        ring = coords[0]
        if not isinstance(ring, list) or len(ring) < 4 or ring[0] != ring[-1]:
            raise PlanError(f"{where}: a fence ring needs at least 3 corners and must be "
                            "closed (first position = last)")
        vertices = []
        for k, position in enumerate(ring[:-1]):
            if not isinstance(position, list) or len(position) not in (2, 3):
                raise PlanError(f"{where} corner {k}: not [lon, lat]")
            vertices.append(lat_lon(position[1], position[0], f"{where} corner {k}"))
        self.polygons.append(FencePolygon(inclusion, tuple(vertices)))

    def _rally(self, where: str, props: dict[str, Any], geom: dict[str, Any]) -> None:
        if geom.get("type") != "Point":
            raise PlanError(f"{where}: a rally point is a Point")
        lat, lon, alt, problem = self._above_home(geom.get("coordinates"), props, where)
        if alt is None and not problem:
            problem = "a rally point needs an altitude (alt_m, metres above home)"
        if problem:
            self.notes.append(ItemNote(where, "refused", problem))
            return
        assert alt is not None
        self.rally.append(RallyPoint(lat, lon, alt))


def read_geojson(doc: Any) -> PlanContents:
    """The contents of a decoded GeoJSON plan (see the module docstring)."""
    contents = _Reader().read(doc)
    if not contents.targets and not contents.refused:
        raise PlanError("no waypoints in the GeoJSON")
    return contents
