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

from collections.abc import Iterable
from pathlib import Path
from typing import Protocol, TypeVar

import msgspec

from agent.kb.facts import MissionSpec, Target
from agent.messages import MissionStart
from bounded import InputError, csv_rows, parse_json, read_text
from ground.plan_contents import ItemNote, PlanContents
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

SHOWN_REFUSALS = 3
"""Refused items named in a PlanError's one line (`plan_notes` lists them all)."""

__all__ = [
    "MAX_ID_CHARS",
    "PLAN_LIMITS",
    "PlanError",
    "check_sendable",
    "flyable",
    "parse_plan",
    "parse_plan_contents",
    "plan_notes",
    "read_plan",
    "read_plan_contents",
]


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


class Reviewed(Protocol):
    """A plan read for the fleet: its refused items, and whether anything is left to fly."""

    @property
    def refused(self) -> tuple[ItemNote, ...]: ...

    @property
    def has_work(self) -> bool: ...


R = TypeVar("R", bound=Reviewed)


def flyable(contents: R, *, skip_refused: bool = False) -> R:
    """The contents to send: PlanError naming every refused item and why, unless
    `skip_refused` (then they are left out) and something is left to fly."""
    refused = contents.refused
    if refused and not skip_refused:
        shown = "; ".join(n.line() for n in refused[:SHOWN_REFUSALS])
        more = len(refused) - SHOWN_REFUSALS
        raise PlanError(f"{len(refused)} item(s) cannot be flown: {shown}"
                        + (f" (and {more} more)" if more > 0 else ""))
    if not contents.has_work:
        raise PlanError("nothing in the plan can be flown")
    return contents


def plan_notes(notes: Iterable[ItemNote]) -> list[str]:
    """One line per item that is not flown as written, for the operator to read."""
    return [n.line() for n in notes]


def read_plan(path: str | Path) -> list[Target]:
    """The waypoints of a plan file; PlanError when it is malformed or any item is refused
    (each named with its reason)."""
    contents = read_plan_contents(path)
    try:
        return list(flyable(contents).targets)
    except PlanError as exc:
        raise PlanError(f"{path}: {exc}") from None


def parse_plan(text: str, suffix: str = "") -> list[Target]:
    """The waypoints of a plan's text (refused items raise PlanError, as read_plan)."""
    return list(flyable(parse_plan_contents(text, suffix)).targets)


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
