"""The coverage plan file: one GeoJSON FeatureCollection (RFC 7946, [lon, lat]) holding the
passes as LineStrings, the target tables as Polygons, the launch sites as Points
(`survey.launch_sites`), and the plan's settings in the top-level member `pvswarm_plan`.
`plan_to_document` writes it; `plan_from_document` reads a decoded one back into a
CoveragePlan, refusing anything malformed with where and why.

Altitudes are metres above the home (take-off) point, flat ground assumed
(`alt_ref: "home"`); they are properties, never a third coordinate (which RFC 7946 reserves
for ellipsoidal height). The full schema is in the README ("The plan file").
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Annotated, Any, Literal, NoReturn, TypeVar

import msgspec
import numpy as np

from survey.camera import CAMERA_KEYS, CameraModel, camera_from_mapping
from survey.footprints import LONLAT_DECIMALS
from survey.geo import EnuFrame
from survey.launch_sites import (
    ROLE_LAUNCH,
    LaunchSite,
    LaunchSiteError,
    check_sites,
    site_feature,
    site_from_feature,
)
from survey.limits import MAX_FEATURES, MAX_ID_CHARS
from survey.passes import Pass
from survey.planner import (
    EDGE_MARGIN,
    CoveragePlan,
    PlanSettings,
    gap_flown_over,
)
from survey.plant import Target, ident_of
from survey.validate import GeometryProblem, table_geometry

PLAN_MEMBER = "pvswarm_plan"
PLAN_VERSION = 1
METRE_DECIMALS = 4
ROLE_PASS, ROLE_TARGET = "pass", "target"
LENGTH_TOLERANCE_M = 0.05
"""How far a pass's stated length may differ from its geometry and capture count."""
HEADING_TOLERANCE_DEG = 1.0
RESOLUTION_TOLERANCE = 0.01
"""Relative disagreement allowed between the altitude, the GSD and the camera."""

Positive = Annotated[float, msgspec.Meta(gt=0.0)]
Fraction = Annotated[float, msgspec.Meta(ge=0.0, le=1.0)]
Longitude = Annotated[float, msgspec.Meta(ge=-180.0, le=180.0)]
Latitude = Annotated[float, msgspec.Meta(ge=-90.0, le=90.0)]
Altitude = Annotated[float, msgspec.Meta(gt=0.0, le=10_000.0)]
Ident = Annotated[str, msgspec.Meta(min_length=1, max_length=MAX_ID_CHARS)]


class PlanDocumentError(ValueError):
    """A plan document that cannot be used, with where and why."""


class Header(msgspec.Struct):
    version: int
    camera: dict[str, Any]
    gsd_cm: Positive
    altitude_m: Altitude
    footprint_m: tuple[Positive, Positive]
    front_overlap: Fraction
    side_overlap: Fraction
    speed_m_s: Positive
    speed_limited_by: str
    line_spacing_m: Positive
    capture_spacing_m: Positive
    origin: tuple[Longitude, Latitude]
    ceiling_m: Altitude
    min_altitude_m: Altitude
    max_gap_m: Annotated[float, msgspec.Meta(ge=0.0)]
    min_capture_interval_s: Annotated[float, msgspec.Meta(ge=0.0)]
    max_speed_m_s: Positive | None = None
    line_heading_deg: Annotated[float, msgspec.Meta(ge=-360.0, le=360.0)] | None = None
    alt_ref: Literal["home"] = "home"
    edge_margin: Fraction = EDGE_MARGIN


class PassProperties(msgspec.Struct):
    role: Literal["pass"]
    id: Ident
    altitude_m: Altitude
    speed_m_s: Positive
    heading_deg: Annotated[float, msgspec.Meta(ge=0.0, lt=360.0)]
    capture_spacing_m: Positive
    captures: Annotated[int, msgspec.Meta(ge=1)]
    length_m: Annotated[float, msgspec.Meta(ge=0.0)]
    band_m: tuple[Annotated[float, msgspec.Meta(le=0.0)], Annotated[float, msgspec.Meta(ge=0.0)]]
    reach_m: tuple[Annotated[float, msgspec.Meta(ge=0.0)], Annotated[float, msgspec.Meta(ge=0.0)]]
    targets: tuple[Ident, ...]
    alt_ref: Literal["home"] = "home"


S = TypeVar("S")


def _convert(value: Any, kind: type[S], where: str) -> S:
    try:
        return msgspec.convert(value, kind)
    except msgspec.ValidationError as exc:
        text = str(exc)
        message, _, path = text.partition(" - at `$")
        field = path.rstrip("`")
        _refuse(f"{where}{'.' + field.lstrip('.') if field else ''}: "
                f"{message[0].lower()}{message[1:]}")


def _refuse(message: str) -> NoReturn:
    raise PlanDocumentError(message)


def _m(value: float) -> float:
    return round(float(value), METRE_DECIMALS)


def _lonlat(frame: EnuFrame, points: Iterable[tuple[float, float]]) -> list[list[float]]:
    coords = frame.to_lonlat(np.asarray(list(points), dtype=np.float64))
    return [[round(float(lon), LONLAT_DECIMALS), round(float(lat), LONLAT_DECIMALS)]
            for lon, lat in coords]


def _camera(camera: CameraModel) -> dict[str, Any]:
    return {"name": camera.name, **{k: getattr(camera, k) for k in CAMERA_KEYS}}


def _header(plan: CoveragePlan) -> dict[str, Any]:
    s = plan.settings
    return {
        "version": PLAN_VERSION, "camera": _camera(plan.camera),
        "gsd_cm": _m(s.gsd_m * 100), "altitude_m": _m(plan.altitude_m), "alt_ref": "home",
        "footprint_m": [_m(plan.footprint_m[0]), _m(plan.footprint_m[1])],
        "front_overlap": s.front_overlap, "side_overlap": s.side_overlap,
        "speed_m_s": _m(plan.speed_m_s), "speed_limited_by": plan.speed_limited_by,
        "blur_limit_m_s": _m(plan.blur_limit_m_s), "max_speed_m_s": s.max_speed_m_s,
        "line_spacing_m": _m(plan.line_spacing_m),
        "capture_spacing_m": _m(plan.capture_spacing_m),
        "edge_margin": EDGE_MARGIN, "ceiling_m": s.ceiling_m,
        "min_altitude_m": s.min_altitude_m,
        "max_gap_m": gap_flown_over(s, plan.footprint_m[0] * (0.5 - EDGE_MARGIN)),
        "min_capture_interval_s": s.min_capture_interval_s,
        "line_heading_deg": s.line_heading_deg,
        "origin": list(plan.frame.origin),
    }


def pass_feature(frame: EnuFrame, p: Pass) -> dict[str, Any]:
    """A pass as a GeoJSON LineString feature (also used for re-fly passes)."""
    return {
        "type": "Feature", "id": p.id,
        "geometry": {"type": "LineString", "coordinates": _lonlat(frame, [p.start, p.end])},
        "properties": {
            "role": ROLE_PASS, "id": p.id, "altitude_m": _m(p.altitude_m), "alt_ref": "home",
            "speed_m_s": _m(p.speed_m_s), "heading_deg": round(p.heading_deg, 6) % 360.0,
            "capture_spacing_m": _m(p.capture_spacing_m), "captures": p.captures,
            "length_m": _m(p.length_m),
            "band_m": [_m(p.band_m[0]), _m(p.band_m[1])],
            "reach_m": [_m(p.reach_m[0]), _m(p.reach_m[1])],
            "targets": list(p.targets),
        },
    }


def _target_feature(target: Target) -> dict[str, Any]:
    geometry = target.lonlat.__geo_interface__
    return {"type": "Feature", "id": target.id,
            "geometry": {"type": geometry["type"], "coordinates": _lists(geometry["coordinates"])},
            "properties": {"role": ROLE_TARGET, "id": target.id}}


def _lists(node: Any) -> Any:
    """Shapely's nested tuples as lists, the plant's coordinates kept as they were given."""
    if isinstance(node, tuple | list):
        return [_lists(n) for n in node]
    return node


def plan_to_document(plan: CoveragePlan) -> dict[str, Any]:
    """The plan file's content: passes first (in plan order), then the targets, then the
    launch sites."""
    features = [pass_feature(plan.frame, p) for p in plan.passes]
    features += [_target_feature(t) for t in plan.targets]
    features += [site_feature(s) for s in plan.launch_sites]
    return {"type": "FeatureCollection", PLAN_MEMBER: _header(plan), "features": features}


# ---- reading ---------------------------------------------------------------------------


def _settings(header: Header) -> tuple[CameraModel, PlanSettings]:
    try:
        camera = camera_from_mapping(header.camera, name=str(header.camera.get("name",
                                                                              "custom")))
    except (ValueError, TypeError) as exc:
        raise PlanDocumentError(f"{PLAN_MEMBER}.camera.{exc}") from None
    if header.version != PLAN_VERSION:
        raise PlanDocumentError(f"{PLAN_MEMBER}.version {header.version} is not the plan "
                                f"version this pvswarm reads ({PLAN_VERSION})")
    expected = camera.altitude_for_gsd(header.gsd_cm / 100)
    if abs(expected - header.altitude_m) > RESOLUTION_TOLERANCE * expected:
        raise PlanDocumentError(
            f"{PLAN_MEMBER}.altitude_m {header.altitude_m:g} does not give gsd_cm "
            f"{header.gsd_cm:g} with this camera (that needs {expected:.2f} m)")
    along, across = camera.footprint_m(header.altitude_m)
    if any(abs(a - b) > RESOLUTION_TOLERANCE * b
           for a, b in zip(header.footprint_m, (along, across), strict=True)):
        raise PlanDocumentError(f"{PLAN_MEMBER}.footprint_m {list(header.footprint_m)} is not "
                                f"this camera's at {header.altitude_m:g} m "
                                f"([{along:.3f}, {across:.3f}])")
    settings = PlanSettings(
        gsd_m=header.gsd_cm / 100, front_overlap=header.front_overlap,
        side_overlap=header.side_overlap, max_speed_m_s=header.max_speed_m_s,
        ceiling_m=header.ceiling_m, min_altitude_m=header.min_altitude_m,
        max_gap_m=header.max_gap_m, min_capture_interval_s=header.min_capture_interval_s,
        line_heading_deg=header.line_heading_deg)
    return camera, settings


def _pass_ends(coordinates: Any, where: str) -> list[tuple[float, float]]:
    if not isinstance(coordinates, list) or len(coordinates) != 2:
        _refuse(f"{where}: a pass is a LineString of exactly 2 positions (start, end)")
    ends = []
    for k, position in enumerate(coordinates):
        ok = isinstance(position, list) and len(position) in (2, 3) and all(
            isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
            for v in position)
        if not ok or not (-180 <= position[0] <= 180 and -90 <= position[1] <= 90):
            _refuse(f"{where}: position {k} {position!r} is not WGS84 [lon, lat]")
        ends.append((float(position[0]), float(position[1])))
    return ends


def _check_within_footprint(props: PassProperties, camera: CameraModel, where: str) -> None:
    """A pass's cells must lie inside its captures' footprints and its speed within the blur
    limit, or its frames would not image what it answers for."""
    along, across = camera.footprint_m(props.altitude_m)
    slack = LENGTH_TOLERANCE_M
    if max(-props.band_m[0], props.band_m[1]) > across / 2 + slack:
        _refuse(f"{where}: band_m {list(props.band_m)} reaches beyond the footprint's half "
                f"width ({across / 2:.3f} m at {props.altitude_m:g} m)")
    if max(props.reach_m) > along / 2 + slack or props.capture_spacing_m > along + slack:
        _refuse(f"{where}: reach_m {list(props.reach_m)} or capture_spacing_m "
                f"{props.capture_spacing_m:g} leaves ground between frames (footprint along "
                f"{along:.3f} m)")
    blur = camera.max_speed_m_s(props.altitude_m)
    if props.speed_m_s > blur * (1 + RESOLUTION_TOLERANCE):
        _refuse(f"{where}: speed_m_s {props.speed_m_s:g} is above the blur limit "
                f"({blur:.3f} m/s at {props.altitude_m:g} m)")


def _pass(frame: EnuFrame, feature: dict[str, Any], where: str, header: Header,
          camera: CameraModel) -> Pass:
    props = _convert(feature.get("properties"), PassProperties, where)
    where = f"{where} ({props.id})"
    _check_within_footprint(props, camera, where)
    geometry = feature.get("geometry")
    if not isinstance(geometry, dict) or geometry.get("type") != "LineString":
        _refuse(f"{where}: a pass needs a LineString geometry")
    ends = frame.to_enu(_pass_ends(geometry.get("coordinates"), where))
    start, end = (float(ends[0, 0]), float(ends[0, 1])), (float(ends[1, 0]), float(ends[1, 1]))
    length = math.dist(start, end)
    spaced = (props.captures - 1) * props.capture_spacing_m
    if abs(length - props.length_m) > LENGTH_TOLERANCE_M or abs(
            spaced - props.length_m) > LENGTH_TOLERANCE_M:
        _refuse(f"{where}: length_m {props.length_m:g} disagrees with its ends ({length:.3f} m) "
                f"or with {props.captures} captures {props.capture_spacing_m:g} m apart")
    if length > LENGTH_TOLERANCE_M:
        heading = math.degrees(math.atan2(end[0] - start[0], end[1] - start[1])) % 360.0
        off = abs((heading - props.heading_deg + 180.0) % 360.0 - 180.0)
        if off > HEADING_TOLERANCE_DEG:
            _refuse(f"{where}: heading_deg {props.heading_deg:g} is not the direction from "
                    f"start to end ({heading:.1f})")
    if props.altitude_m > header.ceiling_m:
        _refuse(f"{where}: altitude_m {props.altitude_m:g} is above the plan's ceiling "
                f"({header.ceiling_m:g} m)")
    return Pass(props.id, start, end, props.altitude_m, props.speed_m_s, props.heading_deg,
                props.capture_spacing_m, props.captures, props.band_m, props.reach_m,
                props.targets)


def _target(frame: EnuFrame, feature: dict[str, Any], where: str) -> Target:
    props = feature.get("properties")
    ident = ident_of(props.get("id") if isinstance(props, dict) else None)
    if ident is None:
        _refuse(f"{where}: a target needs properties.id (1-{MAX_ID_CHARS} characters)")
    where = f"{where} ({ident})"
    geometry = feature.get("geometry")
    if not isinstance(geometry, dict):
        _refuse(f"{where}: has no geometry")
    try:
        shape = table_geometry(geometry.get("type"), geometry.get("coordinates"))
    except GeometryProblem as exc:
        raise PlanDocumentError(f"{where}: {exc}") from None
    return Target(str(ident), shape, frame.geometry_to_enu(shape))


def plan_from_document(doc: Any) -> CoveragePlan:
    """The CoveragePlan of a decoded plan document; PlanDocumentError says where and why."""
    if not isinstance(doc, dict) or doc.get("type") != "FeatureCollection":
        _refuse("not a GeoJSON FeatureCollection")
    if PLAN_MEMBER not in doc:
        _refuse(f"no '{PLAN_MEMBER}' member: not a coverage plan written by pvswarm plan")
    header = _convert(doc[PLAN_MEMBER], Header, PLAN_MEMBER)
    camera, settings = _settings(header)
    frame = EnuFrame(*header.origin)
    features = doc.get("features")
    if not isinstance(features, list) or len(features) > MAX_FEATURES:
        _refuse(f"'features' must be a list of at most {MAX_FEATURES} features")
    passes: list[Pass] = []
    targets: list[Target] = []
    sites: list[LaunchSite] = []
    for index, feature in enumerate(features):
        where = f"feature {index}"
        if not isinstance(feature, dict) or feature.get("type") != "Feature":
            _refuse(f"{where}: not a GeoJSON Feature")
        props = feature.get("properties")
        role = props.get("role") if isinstance(props, dict) else None
        if role == ROLE_PASS:
            passes.append(_pass(frame, feature, where, header, camera))
        elif role == ROLE_TARGET:
            targets.append(_target(frame, feature, where))
        elif role == ROLE_LAUNCH:
            sites.append(_site(feature, where, len(sites)))
        else:
            _refuse(f"{where}: properties.role {role!r} is not 'pass', 'target' or 'launch'")
    _check_ids(passes, targets)
    _check_sites(frame, sites, passes)
    return CoveragePlan(camera, settings, frame, tuple(targets), tuple(passes),
                        header.altitude_m, header.speed_m_s, header.speed_limited_by,
                        header.footprint_m, header.line_spacing_m, header.capture_spacing_m,
                        tuple(sites))


def _site(feature: dict[str, Any], where: str, index: int) -> LaunchSite:
    try:
        return site_from_feature(feature, where, index)
    except LaunchSiteError as exc:
        raise PlanDocumentError(str(exc)) from None


def _check_sites(frame: EnuFrame, sites: list[LaunchSite], passes: list[Pass]) -> None:
    """The sites as `survey.launch_sites.check_sites` wants them, near the passes' ends."""
    ends = frame.to_lonlat([end for p in passes for end in (p.start, p.end)])
    try:
        check_sites(sites, [(float(lat), float(lon)) for lon, lat in ends])
    except LaunchSiteError as exc:
        raise PlanDocumentError(str(exc)) from None


def _check_ids(passes: list[Pass], targets: list[Target]) -> None:
    if not passes:
        _refuse("the plan has no passes")
    if not targets:
        _refuse("the plan has no targets")
    target_ids: set[str] = set()
    for t in targets:
        if t.id in target_ids:
            _refuse(f"target id {t.id!r} appears twice")
        target_ids.add(t.id)
    pass_ids: set[str] = set()
    for p in passes:
        if p.id in pass_ids:
            _refuse(f"pass id {p.id!r} appears twice")
        pass_ids.add(p.id)
        unknown = [t for t in p.targets if t not in target_ids]
        if unknown:
            _refuse(f"pass {p.id}: target {unknown[0]!r} is not among the plan's targets")
