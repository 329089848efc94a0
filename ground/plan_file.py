"""Mission plan files: GeoJSON, CSV and QGroundControl .plan, read into inspection waypoints.

Formats (chosen by content, then extension):
* GeoJSON FeatureCollection (or one Feature) of Points — one waypoint each, id from the
  feature `id` or `properties.id`/`name`, else `wp<n>` — or LineStrings of panel rows — one
  waypoint per vertex, ids `<row>-<k>`, `row` = the feature's id. Coordinates are
  [lon, lat(, alt_m)]; `properties.alt_m` overrides the third coordinate.
* CSV rows `id,lat,lon[,alt_m]`, with or without that header line.
* QGroundControl `.plan`: the mission's simple NAV_WAYPOINT items (command 16).
Any problem raises PlanError naming the feature, line or item and what is wrong; nothing is
returned partially.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from agent.kb.facts import Target

MAV_CMD_NAV_WAYPOINT = 16


class PlanError(ValueError):
    """A plan file that cannot be used, with where and why."""


def read_plan(path: str | Path) -> list[Target]:
    """Parse a plan file; PlanError on anything wrong (the message names the file)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise PlanError(f"{p}: cannot read: {exc}") from None
    try:
        return parse_plan(text, p.suffix.lower())
    except PlanError as exc:
        raise PlanError(f"{p}: {exc}") from None


def parse_plan(text: str, suffix: str = "") -> list[Target]:
    stripped = text.lstrip()
    if suffix == ".csv" or (not stripped.startswith(("{", "[")) and suffix not in (
            ".json", ".geojson", ".plan")):
        return _unique(parse_csv(text))
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise PlanError(
            f"not valid JSON (line {exc.lineno}, column {exc.colno}): {exc.msg}"
        ) from None
    if isinstance(doc, dict) and doc.get("fileType") == "Plan":
        return _unique(parse_qgc_plan(doc))
    return _unique(parse_geojson(doc))


# ---- checks ---------------------------------------------------------------------------


def _number(value: Any, what: str, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | str):
        raise PlanError(f"{where}: {what} {value!r} is not a number")
    try:
        number = float(value)
    except ValueError:
        raise PlanError(f"{where}: {what} {value!r} is not a number") from None
    if not math.isfinite(number):
        raise PlanError(f"{where}: {what} {value!r} is not finite")
    return number


def _point(lat: Any, lon: Any, alt: Any, where: str) -> tuple[float, float, float | None]:
    la, lo = _number(lat, "lat", where), _number(lon, "lon", where)
    if not -90 <= la <= 90:
        raise PlanError(f"{where}: lat {la} outside -90..90 (is the order [lon, lat]?)")
    if not -180 <= lo <= 180:
        raise PlanError(f"{where}: lon {lo} outside -180..180")
    al = None if alt is None or alt == "" else _number(alt, "alt_m", where)
    if al is not None and not -1000 <= al <= 20000:
        raise PlanError(f"{where}: alt_m {al} outside -1000..20000")
    return la, lo, al


def _ident(value: Any, where: str) -> str:
    text = str(value).strip() if isinstance(value, str | int) and not isinstance(
        value, bool) else ""
    if not text or len(text) > 64:
        raise PlanError(f"{where}: id {value!r} must be 1-64 characters")
    return text


def _unique(points: list[Target]) -> list[Target]:
    seen: set[str] = set()
    for p in points:
        if p.id in seen:
            raise PlanError(f"waypoint id {p.id!r} appears twice")
        seen.add(p.id)
    return points


# ---- formats ----------------------------------------------------------------------------


def parse_csv(text: str) -> list[Target]:
    out: list[Target] = []
    rows = csv.reader(io.StringIO(text))
    for lineno, row in enumerate(rows, start=1):
        cells = [c.strip() for c in row]
        if not any(cells) or cells[0].startswith("#"):
            continue
        if lineno == 1 and [c.lower() for c in cells[:3]] == ["id", "lat", "lon"]:
            continue
        where = f"line {lineno}"
        if len(cells) not in (3, 4):
            raise PlanError(f"{where}: expected id,lat,lon[,alt_m], got {len(cells)} fields")
        lat, lon, alt = _point(cells[1], cells[2], cells[3] if len(cells) == 4 else None, where)
        out.append(Target(_ident(cells[0], where), lat, lon, alt))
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
    return [(i, f) for i, f in enumerate(features)]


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
            where = f"feature {index} ({raw_id})"
        geom = feature.get("geometry")
        if not isinstance(geom, dict):
            raise PlanError(f"{where}: has no geometry")
        kind, coords = geom.get("type"), geom.get("coordinates")
        alt_prop = props.get("alt_m")
        if kind == "Point":
            lat, lon, alt = _position(coords, where, alt_prop)
            fid = _ident(raw_id, where) if raw_id is not None else f"wp{index + 1}"
            out.append(Target(fid, lat, lon, alt))
        elif kind == "LineString":
            if not isinstance(coords, list) or len(coords) < 2:
                raise PlanError(f"{where}: a LineString needs at least 2 positions")
            row = _ident(raw_id, where) if raw_id is not None else f"row{index + 1}"
            for k, position in enumerate(coords):
                lat, lon, alt = _position(position, f"{where} vertex {k}", alt_prop)
                out.append(Target(f"{row}-{k}", lat, lon, alt, row=row))
        else:
            raise PlanError(f"{where}: geometry {kind!r} is not supported (Point or LineString)")
    if not out:
        raise PlanError("no waypoints in the GeoJSON")
    return out


def _position(coords: Any, where: str, alt_prop: Any) -> tuple[float, float, float | None]:
    if not isinstance(coords, list) or len(coords) not in (2, 3):
        raise PlanError(f"{where}: coordinates {coords!r} are not [lon, lat] or [lon, lat, alt]")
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
            raise PlanError(f"{where}: complex items ({item.get('complexItemType')}) are not "
                            "supported; convert the survey to waypoints")
        if item.get("command") != MAV_CMD_NAV_WAYPOINT:
            continue
        params = item.get("params")
        if not isinstance(params, list) or len(params) != 7:
            raise PlanError(f"{where}: params must be a list of 7 numbers")
        lat, lon, alt = _point(params[4], params[5], params[6], where)
        jump = item.get("doJumpId", index + 1)
        out.append(Target(f"wp{_ident(jump, where)}", lat, lon, alt))
    if not out:
        raise PlanError("no NAV_WAYPOINT items in the plan")
    return out
