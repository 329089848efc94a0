"""Mission plan files: GeoJSON, CSV and QGroundControl .plan, read into what the fleet flies.

Formats (chosen by content, then extension):
* GeoJSON (`ground.plan_geojson`): points and panel-row lines, and fence, rally and home
  features; altitudes as RFC 7946 says unless `alt_ref: "home"`.
* CSV rows `id,lat,lon[,alt_m]` (metres above home), with or without that header line.
* QGroundControl `.plan` (`ground.plan_qgc`): waypoints with their frame honoured, Survey and
  Corridor Scan items as a coverage plan, `geoFence` and `rallyPoints`.

What a plan may hold is what the fleet accepts, taken from the fleet's own types
(`ground.plan_values`). The file is bounded before it is parsed (`PLAN_LIMITS`: size,
nesting, number length, values; see `bounded`). A malformed file raises PlanError, one line
naming the file, the feature, line or item, and the key; an item that is well-formed but
cannot be flown is a note (`PlanContents.notes`) with the reason, so an operator sees every
one before anything is sent.
"""

from __future__ import annotations

from pathlib import Path

import msgspec

from agent.kb.facts import MissionSpec, Target
from agent.messages import MissionStart
from bounded import InputError, csv_rows, parse_json, read_text
from ground.plan_contents import PlanContents
from ground.plan_geojson import read_geojson
from ground.plan_qgc import read_qgc_plan
from ground.plan_values import (
    MAX_ID_CHARS,
    PLAN_LIMITS,
    PlanError,
    count,
    ident,
    point,
    unique,
)

__all__ = ["MAX_ID_CHARS", "PLAN_LIMITS", "PlanError", "check_sendable", "parse_plan",
           "parse_plan_contents", "read_plan", "read_plan_contents"]


def read_plan_contents(path: str | Path) -> PlanContents:
    """Parse a plan file; PlanError on anything malformed (the message names the file)."""
    p = Path(path)
    try:
        text = read_text(p, PLAN_LIMITS, encoding="utf-8-sig")
        return parse_plan_contents(text, p.suffix.lower())
    except (PlanError, InputError) as exc:
        raise PlanError(f"{p}: {exc}") from None


def parse_plan_contents(text: str, suffix: str = "") -> PlanContents:
    """A plan's contents from its text; PlanError (without the file name) when malformed."""
    if len(text) > PLAN_LIMITS.max_bytes:
        raise PlanError(f"{len(text)} characters, over the limit of {PLAN_LIMITS.max_bytes}")
    stripped = text.lstrip("\ufeff \t\r\n")
    try:
        if suffix == ".csv" or (not stripped.startswith(("{", "[")) and suffix not in (
                ".json", ".geojson", ".plan")):
            return PlanContents(tuple(unique(parse_csv(text))))
        doc = parse_json(text, PLAN_LIMITS)
    except InputError as exc:
        raise PlanError(str(exc)) from None
    if isinstance(doc, dict) and doc.get("fileType") == "Plan":
        contents = read_qgc_plan(doc)
    else:
        contents = read_geojson(doc)
    unique(list(contents.targets))
    return contents


def refusal_text(contents: PlanContents) -> str:
    """Every refused item, one per line ('' when none is)."""
    return "\n".join(n.line() for n in contents.refused)


def read_plan(path: str | Path) -> list[Target]:
    """The waypoints of a plan file; PlanError when it is malformed or any item is refused
    (each named with its reason)."""
    contents = read_plan_contents(path)
    if contents.refused:
        raise PlanError(f"{path}: {len(contents.refused)} item(s) cannot be flown: "
                        + "; ".join(n.line() for n in contents.refused))
    return list(contents.targets)


def parse_plan(text: str, suffix: str = "") -> list[Target]:
    """The waypoints of a plan's text (refused items raise PlanError, as read_plan)."""
    contents = parse_plan_contents(text, suffix)
    if contents.refused:
        raise PlanError("; ".join(n.line() for n in contents.refused))
    return list(contents.targets)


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
        lat, lon, alt = point(cells[1], cells[2], cells[3] if len(cells) == 4 else None, where)
        out.append(Target(ident(cells[0], where), lat, lon, alt))
        count(out, where)
    if not out:
        raise PlanError("no waypoints in the CSV")
    return out
