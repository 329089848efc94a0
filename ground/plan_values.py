"""The checks every plan format shares: numbers, positions and ids as the fleet accepts them,
and PlanError, the one-line refusal naming where and why (values cut short)."""

from __future__ import annotations

import math
from typing import Any

import msgspec

from agent.kb.facts import MAX_ALTITUDE_M, Target
from agent.kb.facts import Id as FactId
from auction.messages import MAX_WAYPOINTS
from auction.model import Alt, Lat, Lon, WaypointId
from bounded import Limits, clip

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


def number(value: Any, what: str, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | str):
        raise PlanError(f"{where}: {what} {clip(value)} is not a number")
    if isinstance(value, str) and len(value) > PLAN_LIMITS.max_number_chars:
        raise PlanError(f"{where}: {what} {clip(value)} is not a number")
    try:
        result = float(value)
    except (ValueError, OverflowError):
        raise PlanError(f"{where}: {what} {clip(value)} is not a number") from None
    if not math.isfinite(result):
        raise PlanError(f"{where}: {what} {clip(value)} is not finite")
    return result


def optional_number(value: Any, what: str, where: str) -> float | None:
    return None if value is None or value == "" else number(value, what, where)


def lat_lon(lat: Any, lon: Any, where: str) -> tuple[float, float]:
    la, lo = number(lat, "lat", where), number(lon, "lon", where)
    if not LAT_RANGE[0] <= la <= LAT_RANGE[1]:
        raise PlanError(f"{where}: lat {la} outside {LAT_RANGE[0]:g}..{LAT_RANGE[1]:g} "
                        "(is the order [lon, lat]?)")
    if not LON_RANGE[0] <= lo <= LON_RANGE[1]:
        raise PlanError(f"{where}: lon {lo} outside {LON_RANGE[0]:g}..{LON_RANGE[1]:g}")
    return la, lo


def point(lat: Any, lon: Any, alt: Any, where: str) -> tuple[float, float, float | None]:
    la, lo = lat_lon(lat, lon, where)
    al = optional_number(alt, "alt_m", where)
    if al is not None and not ALT_RANGE[0] <= al <= ALT_RANGE[1]:
        raise PlanError(f"{where}: alt_m {al} outside {ALT_RANGE[0]:g}..{ALT_RANGE[1]:g}")
    return la, lo, al


def altitude_problem(alt_m: float) -> str:
    """Why a height above home cannot be flown ('' when it can)."""
    if alt_m <= 0:
        return f"altitude {alt_m:.1f} m is at or below the take-off point"
    if alt_m > MAX_ALTITUDE_M:
        return f"{alt_m:.1f} m above home, over the {MAX_ALTITUDE_M:g} m ceiling"
    return ""


def ident(value: Any, where: str, key: str = "id") -> str:
    """A waypoint id as the fleet accepts it (checked after it was derived from the file)."""
    text = str(value).strip() if isinstance(value, str | int) and not isinstance(
        value, bool) else ""
    if not text or len(text) > MAX_ID_CHARS:
        raise PlanError(f"{where}: {key} {clip(value)} must be 1-{MAX_ID_CHARS} characters "
                        "(as the fleet's waypoint ids)")
    return text


def where_id(raw: Any) -> str:
    """How an item's own id shows in a message: as written when short, else cut."""
    return raw if isinstance(raw, str) and len(raw) <= SHOWN_ID_CHARS else clip(raw, SHOWN_ID_CHARS)


def unique(points: list[Target]) -> list[Target]:
    seen: set[str] = set()
    for p in points:
        if p.id in seen:
            raise PlanError(f"waypoint id {clip(p.id)} appears twice")
        seen.add(p.id)
    return points


def count(out: list[Target], where: str) -> None:
    if len(out) > MAX_WAYPOINTS:
        raise PlanError(f"{where}: more than {MAX_WAYPOINTS} waypoints, the most one mission "
                        "may hold; split the plan")
