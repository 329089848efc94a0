"""The documents the live view serves: `GET /api/state` (a `StateDoc`) and the stream's
`snapshot` (a `StateDoc`) and `update` (an `UpdateDoc`) events. `GET /api/schema` returns
their JSON Schema, generated from these classes, so the types here are the documentation.

Conventions: times are Unix seconds (float); positions are WGS84; lines and rings are
GeoJSON-ordered `[lon, lat]` pairs; altitudes are metres above the drone's home; headings
are degrees clockwise from north; `None` (JSON null) means not known.
"""

from __future__ import annotations

from typing import Literal

import msgspec

SCHEMA_ID = "pvswarm.live-state/1"

LonLat = tuple[float, float]
Link = Literal["ok", "silent", "lost"]
EventKind = Literal[
    "mission", "joined", "lost", "rejoined", "silent", "auction", "handoff", "restart",
    "rejected", "failed", "split", "merged", "fault",
]


class Doc(msgspec.Struct, frozen=True, kw_only=True):
    pass


class DroneDoc(Doc, frozen=True):
    """One drone as the operator sees it. `state` is "lost" while its liveliness is gone,
    else what the drone last reported ("taking off", "inspecting 3/7", "returning", "done",
    "retired: low battery: 22 %", ...); `reported_state` is always the latter."""

    id: str
    lat: float | None
    lon: float | None
    alt: float | None
    heading: float | None
    state: str
    reported_state: str
    link: Link
    battery: float | None
    work: str
    """The waypoint (or pass) it works on or heads for next; empty: none."""
    in_air: bool
    inspected: int
    assigned: int
    rejected: int
    distance_m: float
    incarnation: int
    retired: str
    """Why it handed its work off (empty: it has not)."""
    heard_at: float | None
    """When its last status arrived (this server's clock, like `generated_at`)."""


class WaypointDoc(Doc, frozen=True):
    """An inspection point of the plan and where it stands."""

    id: str
    lat: float
    lon: float
    alt_m: float | None
    row: str
    state: Literal["unassigned", "assigned", "inspected", "failed"]
    drone_id: str | None
    inspected_by: tuple[str, ...]
    rejections: int
    reasons: tuple[str, ...]


class PassDoc(Doc, frozen=True):
    """A pass of a coverage plan (a straight stretch flown at one altitude and heading)."""

    id: str
    line: tuple[LonLat, ...]
    state: Literal["unassigned", "assigned", "inspected", "failed"]
    drone_id: str | None


class TableDoc(Doc, frozen=True):
    """A target polygon of the plant (a PV table or array): its outer ring."""

    id: str
    ring: tuple[LonLat, ...]


class FootprintDoc(Doc, frozen=True):
    """The ground a frame saw."""

    capture_id: str
    drone_id: str
    ring: tuple[LonLat, ...]
    accepted: bool


class GapDoc(Doc, frozen=True):
    """Ground still missing: the stretch of a pass to re-fly."""

    id: str
    pass_id: str
    line: tuple[LonLat, ...]


class PlantDoc(Doc, frozen=True):
    """The plan's geometry: waypoints always; tables and passes when the plan has them."""

    waypoints: tuple[WaypointDoc, ...] = ()
    passes: tuple[PassDoc, ...] = ()
    tables: tuple[TableDoc, ...] = ()


class MissionDoc(Doc, frozen=True):
    id: str
    name: str
    issued_at: float
    altitude_m: float


class ProgressDoc(Doc, frozen=True):
    """Work items (`unit`) by state; `done` = inspected + failed."""

    unit: Literal["waypoint", "pass"]
    total: int
    inspected: int
    failed: int
    assigned: int
    unassigned: int
    done: int
    rejected_captures: int
    auctions: int


class CoverageDoc(Doc, frozen=True):
    """`kind` "points": the fraction of waypoints inspected; "area": of the target area
    inside accepted footprints (then `target_m2`/`uncovered_m2` are set)."""

    kind: Literal["points", "area"]
    fraction: float
    target_m2: float | None = None
    uncovered_m2: float | None = None


class RejectionDoc(Doc, frozen=True):
    """A capture that failed the quality check; `thumbnail` is the URL path of its small JPEG
    once the drone has sent it."""

    capture_id: str
    waypoint_id: str
    drone_id: str
    at: float
    reasons: tuple[str, ...]
    lat: float
    lon: float
    thumbnail: str | None


class EventDoc(Doc, frozen=True):
    """One line of the timeline; `seq` grows by one per event."""

    seq: int
    at: float
    kind: EventKind
    text: str
    drone_id: str | None = None


class TrackDoc(Doc, frozen=True):
    """A drone's flown track from index `start` on (a snapshot: start 0, the whole track)."""

    start: int
    points: tuple[LonLat, ...]


class StateDoc(Doc, frozen=True, kw_only=True):
    """The whole picture; `ended` once the feed has stopped (the simulation is over)."""

    schema: str = SCHEMA_ID
    generated_at: float
    fleet_id: str
    ended: bool
    mission: MissionDoc | None
    plant: PlantDoc
    progress: ProgressDoc
    coverage: CoverageDoc
    drones: tuple[DroneDoc, ...]
    routes: dict[str, tuple[str, ...]]
    """Each drone's planned work still to do, in order (ids of waypoints or passes)."""
    tracks: dict[str, TrackDoc]
    rejections: tuple[RejectionDoc, ...]
    footprints: tuple[FootprintDoc, ...]
    gaps: tuple[GapDoc, ...]
    events: tuple[EventDoc, ...]
    """The most recent events, oldest first."""


class UpdateDoc(Doc, frozen=True, kw_only=True):
    """What changed since the previous update of the stream: `progress` and `coverage`
    whole; `drones`, `waypoints`, `passes`, `rejections` and `footprints` only the items that
    are new or changed (by id); `routes` only the drones whose route changed; `gaps` whole
    when changed, else null; `events` only new ones; `tracks` each drone's points from
    `start` on (replacing what the client holds from there)."""

    schema: str = SCHEMA_ID
    generated_at: float
    mission_id: str
    ended: bool
    progress: ProgressDoc
    coverage: CoverageDoc
    drones: tuple[DroneDoc, ...]
    routes: dict[str, tuple[str, ...]]
    waypoints: tuple[WaypointDoc, ...]
    passes: tuple[PassDoc, ...]
    rejections: tuple[RejectionDoc, ...]
    footprints: tuple[FootprintDoc, ...]
    gaps: tuple[GapDoc, ...] | None
    events: tuple[EventDoc, ...]
    tracks: dict[str, TrackDoc]


def json_schema() -> dict[str, object]:
    """JSON Schema of the state document and the stream's update."""
    (state, update), components = msgspec.json.schema_components((StateDoc, UpdateDoc))
    return {
        "$id": SCHEMA_ID,
        "title": "pvswarm live view",
        "oneOf": [state, update],
        "$defs": components,
    }
