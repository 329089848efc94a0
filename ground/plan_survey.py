"""QGroundControl Survey and Corridor Scan items as the mission's coverage plan.

MAVSDK's QGC importer flies the waypoints QGC computed into the item (`Items`); it needs a
vehicle, and its transects ignore the rows. Here the item's area and settings are re-planned
with `survey.planner`, so the passes carry what a drone needs to fly and judge them (as a
`pvswarm plan` file does). The rules followed, from QGC's plan format:
* the area: a Survey's `polygon` ([lat, lon] corners); a Corridor Scan's `polyline`, each
  segment a strip `CorridorWidth` wide, flown along;
* `CameraCalc`: sensor (`SensorWidth`/`SensorHeight` mm, `ImageWidth`/`ImageHeight` px,
  `FocalLength` mm, `Landscape`: the image width across the track), `DistanceToSurface` the
  altitude (relative, or AMSL by `DistanceMode` 2 / `DistanceToSurfaceRelative` false, then
  referred to `plannedHomePosition`; terrain modes are refused), `AdjustedFootprintSide` the
  line spacing and `AdjustedFootprintFrontal` the trigger distance (the planner's overlaps
  are set to give exactly these);
* a Survey's `angle`: the compass heading of its transects;
* the speed: the plan's last DO_CHANGE_SPEED before the item, else its `hoverSpeed`, as an
  upper bound under the camera's blur limit.
A "Manual (no camera specs)" camera, a terrain-following item or settings the planner refuses
make the item refused with the reason. Every survey of one plan must share camera and
altitude (one coverage plan has one of each).
"""

from __future__ import annotations

import itertools
import math
from typing import Any

import shapely

from agent.kb.facts import MAX_ALTITUDE_M
from bounded import clip
from ground.plan_contents import Home, ItemNote
from ground.plan_values import PlanError, altitude_problem, lat_lon, number
from survey.camera import CameraModel
from survey.geo import EnuFrame, frame_for
from survey.planner import (
    CoveragePlan,
    PlanRefused,
    PlanSettings,
    check_settings,
    plan_coverage,
)
from survey.plant import Plant, Target

SURVEY, CORRIDOR = "survey", "CorridorScan"
MANUAL_CAMERA = "Manual (no camera specs)"
QGC_EXPOSURE_MS = 1.0
"""QGC's camera has no exposure time: a mapping camera's usual 1/1000 s."""
DISTANCE_MODE_RELATIVE, DISTANCE_MODE_AMSL = 1, 2
MAX_CAMERA_NAME = 64


def _camera(calc: dict[str, Any], where: str) -> CameraModel:
    name = calc.get("CameraName", MANUAL_CAMERA)
    if name == MANUAL_CAMERA:
        raise PlanRefused(f"camera {MANUAL_CAMERA!r} gives no sensor to plan the passes and "
                          "judge the frames with: pick or define the camera in QGroundControl")
    values = {k: number(calc.get(k), k, where) for k in
              ("SensorWidth", "SensorHeight", "ImageWidth", "ImageHeight", "FocalLength")}
    width, height = round(values["ImageWidth"]), round(values["ImageHeight"])
    sensor_width = values["SensorWidth"]
    if calc.get("Landscape", True) is False:
        width, height, sensor_width = height, width, values["SensorHeight"]
    if width <= 0 or sensor_width <= 0:
        raise PlanRefused("the camera's sensor and image sizes must be positive")
    try:
        return CameraModel(str(name)[:MAX_CAMERA_NAME], "rgb", width, height,
                           sensor_width * 1000.0 / width, values["FocalLength"], QGC_EXPOSURE_MS)
    except ValueError as exc:
        raise PlanRefused(f"camera: {exc}") from None


def _altitude(calc: dict[str, Any], home: Home | None, where: str) -> float:
    distance = number(calc.get("DistanceToSurface"), "DistanceToSurface", where)
    mode = calc.get("DistanceMode")
    if mode is None:
        mode = (DISTANCE_MODE_RELATIVE if calc.get("DistanceToSurfaceRelative", True)
                else DISTANCE_MODE_AMSL)
    if mode == DISTANCE_MODE_AMSL:
        if home is None or home.alt_m is None:
            raise PlanRefused(f"altitude {distance:g} m AMSL and the plan has no "
                              "plannedHomePosition altitude to refer it to")
        distance -= home.alt_m
    elif mode != DISTANCE_MODE_RELATIVE:
        raise PlanRefused(f"DistanceMode {clip(mode)} follows the terrain, which is not "
                          "supported")
    problem = altitude_problem(distance)
    if problem:
        raise PlanRefused(problem)
    return distance


def _corners(raw: Any, key: str, least: int, where: str) -> list[tuple[float, float]]:
    """(lon, lat) of a list of [lat, lon]."""
    if not isinstance(raw, list) or len(raw) < least:
        raise PlanError(f"{where}: {key} needs at least {least} [lat, lon] points")
    out = []
    for k, corner in enumerate(raw):
        if not isinstance(corner, list) or len(corner) < 2:
            raise PlanError(f"{where} {key} point {k}: not [lat, lon]")
        lat, lon = lat_lon(corner[0], corner[1], f"{where} {key} point {k}")
        out.append((lon, lat))
    return out


def _areas(item: dict[str, Any], kind: str, frame: EnuFrame, where: str,
           lonlat: list[tuple[float, float]]) -> list[Any]:
    """The item's area(s) in the frame's metres."""
    enu = frame.to_enu(lonlat)
    if kind == SURVEY:
        polygon = shapely.Polygon(enu)
        if not polygon.is_valid or polygon.area == 0.0:
            raise PlanRefused("its polygon's edges cross or it has no area")
        return [polygon]
    width = number(item.get("CorridorWidth"), "CorridorWidth", where)
    if width <= 0:
        raise PlanRefused(f"CorridorWidth {width:g} must be positive")
    strips = [shapely.LineString([a, b]).buffer(width / 2, cap_style="flat")
              for a, b in itertools.pairwise(enu) if math.dist(a, b) > 0]
    if not strips:
        raise PlanRefused("its polyline has no length")
    return strips


class SurveyItems:
    """The Survey and Corridor Scan items of one plan, planned together (`plan`)."""

    def __init__(self, home: Home | None, hover_speed: float | None) -> None:
        self.home = home
        self.hover_speed = hover_speed
        self.areas: list[tuple[str, list[tuple[float, float]], dict[str, Any], str]] = []
        self.camera: CameraModel | None = None
        self.altitude_m: float | None = None
        self.settings: PlanSettings | None = None

    def add(self, index: int, item: dict[str, Any], speed: float | None,
            notes: list[ItemNote]) -> None:
        """Take one ComplexItem (refused in `notes` when it cannot be planned)."""
        where = f"mission item {index}"
        kind = item.get("complexItemType")
        if kind not in (SURVEY, CORRIDOR):
            notes.append(ItemNote(where, "refused", f"complex item {clip(kind)} is not "
                                  "supported (Survey and Corridor Scan are)"))
            return
        where = f"{where} ({kind})"
        transect = item.get("TransectStyleComplexItem")
        calc = transect.get("CameraCalc") if isinstance(transect, dict) else None
        if not isinstance(calc, dict):
            raise PlanError(f"{where}: has no TransectStyleComplexItem.CameraCalc")
        key = "polygon" if kind == SURVEY else "polyline"
        lonlat = _corners(item.get(key), key, 3 if kind == SURVEY else 2, where)
        try:
            _areas(item, kind, frame_for(shapely.MultiPoint(lonlat).bounds), where, lonlat)
            camera, altitude = _camera(calc, where), _altitude(calc, self.home, where)
            settings = self._settings(item, kind, calc, camera=camera, altitude=altitude,
                                      speed=speed, where=where)
            if self.camera is not None and (camera, altitude) != (self.camera, self.altitude_m):
                raise PlanRefused("its camera or altitude differs from the plan's first "
                                  "survey; one coverage plan has one of each")
            if self.settings is not None and settings != self.settings:
                raise PlanRefused("its spacing, angle or speed differs from the plan's first "
                                  "survey; give it a plan of its own")
        except PlanRefused as exc:
            notes.append(ItemNote(where, "refused", str(exc)))
            return
        self.camera, self.altitude_m, self.settings = camera, altitude, settings
        self.areas.append((f"survey{index + 1}", lonlat, item, kind))
        notes.append(ItemNote(where, "planned", f"{camera.name}, {altitude:.1f} m above home, "
                              "passes planned from its area and spacing"))

    def _settings(self, item: dict[str, Any], kind: str, calc: dict[str, Any], *,
                  camera: CameraModel, altitude: float, speed: float | None,
                  where: str) -> PlanSettings:
        along, across = camera.footprint_m(altitude)
        side = number(calc.get("AdjustedFootprintSide"), "AdjustedFootprintSide", where)
        front = number(calc.get("AdjustedFootprintFrontal"), "AdjustedFootprintFrontal", where)
        heading = number(item.get("angle", 0.0), "angle", where) if kind == SURVEY else None
        limit = speed if speed is not None else self.hover_speed
        settings = PlanSettings(gsd_m=camera.gsd_m(altitude), front_overlap=1 - front / along,
                                side_overlap=1 - side / across, max_speed_m_s=limit,
                                ceiling_m=MAX_ALTITUDE_M, line_heading_deg=heading)
        try:
            check_settings(settings)
        except PlanRefused as exc:
            raise PlanRefused(f"line spacing {side:g} m and trigger distance {front:g} m with "
                              f"a {across:.1f} x {along:.1f} m frame at {altitude:.1f} m: "
                              f"{exc}") from None
        return settings

    def plan(self) -> CoveragePlan | None:
        """The coverage plan of every accepted item (None without any)."""
        if not self.areas or self.camera is None or self.settings is None:
            return None
        everything = shapely.MultiPoint([p for _, ll, _, _ in self.areas for p in ll])
        frame = frame_for(everything.bounds)
        targets = []
        for ident, lonlat, item, kind in self.areas:
            for k, area in enumerate(_areas(item, kind, frame, ident, lonlat)):
                name = ident if k == 0 else f"{ident}-{k}"
                targets.append(Target(name, frame.geometry_to_lonlat(area), area))
        try:
            return plan_coverage(Plant(frame, tuple(targets)), self.camera, self.settings)
        except PlanRefused as exc:
            raise PlanError(f"the survey cannot be planned: {exc}") from None
