"""Mission plan files: GeoJSON, CSV and QGroundControl .plan, read into inspection waypoints.

Formats (chosen by content, then extension):
* GeoJSON FeatureCollection (or one Feature) of Points — one waypoint each, id from the
  feature `id` or `properties.id`/`name`, else `wp<n>` — or LineStrings of panel rows — one
  waypoint per vertex, ids `<row>-<k>`, `row` = the feature's id. Coordinates are
  [lon, lat(, alt_m)]; `properties.alt_m` overrides the third coordinate.
* CSV rows `id,lat,lon[,alt_m]`, with or without that header line.
* QGroundControl `.plan`: the mission's simple NAV_WAYPOINT items (command 16).

What a plan may hold is what the fleet accepts, taken from the fleet's own types: waypoint ids
(after deriving `<row>-<k>` or `wp<n>`) as long as a waypoint id may be, coordinates within the
auction's ranges, at most `auction.messages.MAX_WAYPOINTS` waypoints. The file is bounded
before it is parsed (`PLAN_LIMITS`: size, nesting, number length, values; see `bounded`). Any
problem raises PlanError, one line naming the file, the feature, line or item, and the key,
with offending values cut short; nothing is returned partially.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import msgspec

from agent.kb.facts import Id as FactId
from agent.kb.facts import MissionSpec, Target
from agent.messages import MissionStart
from auction.messages import MAX_WAYPOINTS
from auction.model import Alt, Lat, Lon, WaypointId
from bounded import InputError, Limits, clip, csv_rows, parse_json, read_text

MAV_CMD_NAV_WAYPOINT = 16
PLAN_BYTES_PER_WAYPOINT = 4096  # a pretty-printed QGC item with its companions: 1-2 KB
PLAN_CONTAINERS_PER_WAYPOINT = 32
PLAN_VALUES_PER_WAYPOINT = 256
SHOWN_ID_CHARS = 24
PLAN_LIMITS = Limits(
    max_bytes=max(2**20, MAX_WAYPOINTS * PLAN_BYTES_PER_WAYPOINT),
    max_depth=32,
    max_containers=MAX_WAYPOINTS * PLAN_CONTAINERS_PER_WAYPOINT,
    max_values=MAX_WAYPOINTS * PLAN_VALUES_PER_WAYPOINT,
)


def _limit(annotated: Any, name: str) -> Any:
    """A constraint (`max_length`, `ge`, `le`) of one of the fleet's annotated types."""
    value = getattr(msgspec.inspect.type_info(annotated), name)
    assert value is not None, f"{annotated} has no {name}"
    return value


MAX_ID_CHARS: int = min(_limit(WaypointId, "max_length"), _limit(FactId, "max_length"))
LAT_RANGE = (_limit(Lat, "ge"), _limit(Lat, "le"))
LON_RANGE = (_limit(Lon, "ge"), _limit(Lon, "le"))
ALT_RANGE = (_limit(Alt, "ge"), _limit(Alt, "le"))


class PlanError(ValueError):
    """A plan file that cannot be used, with where and why (one bounded line)."""


def read_plan(path: str | Path) -> list[Target]:
    """Parse a plan file; PlanError on anything wrong (the message names the file)."""
    p = Path(path)
    try:
        text = read_text(p, PLAN_LIMITS, encoding="utf-8-sig")
        return parse_plan(text, p.suffix.lower())
    except (PlanError, InputError) as exc:
        raise PlanError(f"{p}: {exc}") from None


def parse_plan(text: str, suffix: str = "") -> list[Target]:
    """Waypoints from a plan's text; PlanError (without the file name) on anything wrong."""
    if len(text) > PLAN_LIMITS.max_bytes:
        raise PlanError(f"{len(text)} characters, over the limit of {PLAN_LIMITS.max_bytes}")
    stripped = text.lstrip("\ufeff \t\r\n")
    try:
        if suffix == ".csv" or (not stripped.startswith(("{", "[")) and suffix not in (
                ".json", ".geojson", ".plan")):
            return _unique(parse_csv(text))
        doc = parse_json(text, PLAN_LIMITS)
    except InputError as exc:
        raise PlanError(str(exc)) from None
    if isinstance(doc, dict) and doc.get("fileType") == "Plan":
        return _unique(parse_qgc_plan(doc))
    return _unique(parse_geojson(doc))


def check_sendable(spec: MissionSpec, max_payload: int) -> None:
    """PlanError unless every drone would take `spec` (its checks, one message's size)."""
    try:
        spec.check()
    except ValueError as exc:
        raise PlanError(f"the fleet would refuse this mission: {exc}") from None
    size = len(msgspec.msgpack.encode(MissionStart(spec=spec)))
    if size > max_payload:
        raise PlanError(f"the mission is {size} bytes, over the {max_payload} bytes one "
                        f"message may carry ({len(spec.waypoints)} waypoints); split the plan")


# ---- checks ---------------------------------------------------------------------------


def _number(value: Any, what: str, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | str):
        raise PlanError(f"{where}: {what} {clip(value)} is not a number")
    if isinstance(value, str) and len(value) > PLAN_LIMITS.max_number_chars:
        raise PlanError(f"{where}: {what} {clip(value)} is not a number")
    try:
        number = float(value)
    except (ValueError, OverflowError):
        raise PlanError(f"{where}: {what} {clip(value)} is not a number") from None
    if not math.isfinite(number):
        raise PlanError(f"{where}: {what} {clip(value)} is not finite")
    return number


def _point(lat: Any, lon: Any, alt: Any, where: str) -> tuple[float, float, float | None]:
    la, lo = _number(lat, "lat", where), _number(lon, "lon", where)
    if not LAT_RANGE[0] <= la <= LAT_RANGE[1]:
        raise PlanError(f"{where}: lat {la} outside {LAT_RANGE[0]:g}..{LAT_RANGE[1]:g} "
                        "(is the order [lon, lat]?)")
    if not LON_RANGE[0] <= lo <= LON_RANGE[1]:
        raise PlanError(f"{where}: lon {lo} outside {LON_RANGE[0]:g}..{LON_RANGE[1]:g}")
    al = None if alt is None or alt == "" else _number(alt, "alt_m", where)
    if al is not None and not ALT_RANGE[0] <= al <= ALT_RANGE[1]:
        raise PlanError(f"{where}: alt_m {al} outside {ALT_RANGE[0]:g}..{ALT_RANGE[1]:g}")
    return la, lo, al


def _ident(value: Any, where: str, key: str = "id") -> str:
    """A waypoint id as the fleet accepts it (checked after it was derived from the file)."""
    text = str(value).strip() if isinstance(value, str | int) and not isinstance(
        value, bool) else ""
    if not text or len(text) > MAX_ID_CHARS:
        raise PlanError(f"{where}: {key} {clip(value)} must be 1-{MAX_ID_CHARS} characters "
                        "(as the fleet's waypoint ids)")
    return text


def _where_id(raw: Any) -> str:
    """How an item's own id shows in a message: as written when short, else cut."""
    return raw if isinstance(raw, str) and len(raw) <= SHOWN_ID_CHARS else clip(raw, SHOWN_ID_CHARS)


def _unique(points: list[Target]) -> list[Target]:
    seen: set[str] = set()
    for p in points:
        if p.id in seen:
            raise PlanError(f"waypoint id {clip(p.id)} appears twice")
        seen.add(p.id)
    return points


def _count(out: list[Target], where: str) -> None:
    if len(out) > MAX_WAYPOINTS:
        raise PlanError(f"{where}: more than {MAX_WAYPOINTS} waypoints, the most one mission "
                        "may hold; split the plan")


# ---- formats ----------------------------------------------------------------------------


def parse_csv(text: str) -> list[Target]:
    out: list[Target] = []
    for lineno, cells in csv_rows(text, PLAN_LIMITS):
        if not any(cells) or cells[0].startswith("#"):
            continue
        if lineno == 1 and [c.lower() for c in cells[:3]] == ["id", "lat", "lon"]:
            continue
        where = f"line {lineno}"
        if len(cells) not in (3, 4):
            raise PlanError(f"{where}: expected id,lat,lon[,alt_m], got {len(cells)} fields")
        lat, lon, alt = _point(cells[1], cells[2], cells[3] if len(cells) == 4 else None, where)
        out.append(Target(_ident(cells[0], where), lat, lon, alt))
        _count(out, where)
    if not out:
        raise PlanError("no waypoints in the CSV")
    return out


def _features(doc: Any) -> Iterable[tuple[int, dict[str, Any]]]:
    if isinstance(doc, dict) and doc.get("type") == "Feature":
        return [(0, doc)]
    if not isinstance(doc, dict) or doc.get("type") != "FeatureCollection":
        raise PlanError("not a GeoJSON FeatureCollection or Feature")
    features = doc.get("features")
    if not isinstance(features, list):
        raise PlanError("FeatureCollection has no 'features' list")
    return enumerate(features)


def parse_geojson(doc: Any) -> list[Target]:
    out: list[Target] = []
    for index, feature in _features(doc):
        where = f"feature {index}"
        if not isinstance(feature, dict) or feature.get("type") != "Feature":
            raise PlanError(f"{where}: not a GeoJSON Feature")
        props = feature.get("properties") or {}
        if not isinstance(props, dict):
            raise PlanError(f"{where}: properties must be an object")
        raw_id = feature.get("id", props.get("id", props.get("name")))
        if raw_id is not None:
            where = f"feature {index} ({_where_id(raw_id)})"
        geom = feature.get("geometry")
        if not isinstance(geom, dict):
            raise PlanError(f"{where}: has no geometry")
        kind, coords = geom.get("type"), geom.get("coordinates")
        alt_prop = props.get("alt_m")
        if kind == "Point":
            lat, lon, alt = _position(coords, where, alt_prop)
            fid = _ident(raw_id, where) if raw_id is not None else f"wp{index + 1}"
            out.append(Target(_ident(fid, where), lat, lon, alt))
        elif kind == "LineString":
            if not isinstance(coords, list) or len(coords) < 2:
                raise PlanError(f"{where}: a LineString needs at least 2 positions")
            row = _ident(raw_id, where) if raw_id is not None else f"row{index + 1}"
            for k, position in enumerate(coords):
                vertex = f"{where} vertex {k}"
                lat, lon, alt = _position(position, vertex, alt_prop)
                wid = _ident(f"{row}-{k}", vertex, "waypoint id <row>-<k>")
                out.append(Target(wid, lat, lon, alt, row=row))
                _count(out, vertex)
        else:
            raise PlanError(f"{where}: geometry {clip(kind)} is not supported "
                            "(Point or LineString)")
        _count(out, where)
    if not out:
        raise PlanError("no waypoints in the GeoJSON")
    return out


def _position(coords: Any, where: str, alt_prop: Any) -> tuple[float, float, float | None]:
    if not isinstance(coords, list) or len(coords) not in (2, 3):
        raise PlanError(f"{where}: coordinates {clip(coords)} are not [lon, lat] or "
                        "[lon, lat, alt]")
    alt = alt_prop if alt_prop is not None else (coords[2] if len(coords) == 3 else None)
    return _point(coords[1], coords[0], alt, where)


def parse_qgc_plan(doc: dict[str, Any]) -> list[Target]:
    mission = doc.get("mission")
    items = mission.get("items") if isinstance(mission, dict) else None
    if not isinstance(items, list):
        raise PlanError("QGroundControl plan has no mission.items list")
    out: list[Target] = []
    for index, item in enumerate(items):
        where = f"mission item {index}"
        if not isinstance(item, dict):
            raise PlanError(f"{where}: not an object")
        if item.get("type") == "ComplexItem":
            raise PlanError(f"{where}: complex items ({clip(item.get('complexItemType'))}) "
                            "are not supported; convert the survey to waypoints")
        if item.get("command") != MAV_CMD_NAV_WAYPOINT:
            continue
        params = item.get("params")
        if not isinstance(params, list) or len(params) != 7:
            raise PlanError(f"{where}: params must be a list of 7 numbers")
        lat, lon, alt = _point(params[4], params[5], params[6], where)
        jump = item.get("doJumpId", index + 1)
        if isinstance(jump, bool) or not isinstance(jump, int | str):
            raise PlanError(f"{where}: doJumpId {clip(jump)} is not a number or name")
        out.append(Target(_ident(f"wp{jump}", where, "waypoint id wp<doJumpId>"),
                            lat, lon, alt))
        _count(out, where)
    if not out:
        raise PlanError("no NAV_WAYPOINT items in the plan")
    return out
