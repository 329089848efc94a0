"""The live view's picture of the fleet, built from what a read-only operator hears: drone
statuses, membership changes and the mission state's new facts. Sans-IO: every input carries
its time; `document()` gives the state document of the moment, from the mission state, the
drones reachable now and the rejected captures' thumbnails the operator keeps.

What depends on the mission state alone (waypoints, routes, progress, plant layers) is
recomputed only when the state changed; what a tick adds is the drones' live part.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import pymap3d

from agent.kb.facts import Facts, RejectionFact
from agent.kb.state import MissionState, WaypointState
from agent.messages import DroneStatus, RejectThumbnail
from auction.model import drone_order_key
from ground.web.plant import PlantLayers, PlantSource, points_only
from ground.web.schema import (
    CoverageDoc,
    DroneDoc,
    EventKind,
    Link,
    MissionDoc,
    PlantDoc,
    ProgressDoc,
    RejectionDoc,
    StateDoc,
    TrackDoc,
    WaypointDoc,
)
from ground.web.timeline import Timeline
from swarmlink import MembershipEvent

SILENT_AFTER_S = 5.0
"""A reachable drone whose status is older than this (wall seconds) is shown silent."""
TRACK_STEP_M = 2.0
MAX_TRACK_POINTS = 3000
"""Per drone; past it the track keeps every other point (and is sent again whole)."""
RECENT_EVENTS = 100


@dataclass
class Track:
    """A flown track as [lon, lat] points; `epoch` grows when old points were thinned out."""

    points: list[tuple[float, float]] = field(default_factory=list)
    epoch: int = 0

    def add(self, lon: float, lat: float) -> None:
        if self.points and _metres(self.points[-1], (lon, lat)) < TRACK_STEP_M:
            return
        self.points.append((lon, lat))
        if len(self.points) > MAX_TRACK_POINTS:
            self.points = self.points[::2] + ([self.points[-1]] if len(self.points) % 2 == 0
                                              else [])
            self.epoch += 1


@dataclass(frozen=True)
class Heard:
    """What the operator knows at one moment besides the messages the picture was fed."""

    state: MissionState
    reachable: frozenset[str]
    thumbnails: Mapping[str, RejectThumbnail]


@dataclass(frozen=True)
class MissionPart:
    """Everything that follows from the mission state alone."""

    mission: MissionDoc | None
    waypoints: tuple[WaypointDoc, ...]
    progress: ProgressDoc
    routes: dict[str, tuple[str, ...]]
    retired: dict[str, str]
    layers: PlantLayers


class FleetPicture:
    """See the module docstring. `max_attempts` is the fleet's `[mission] max_attempts`."""

    def __init__(self, fleet_id: str, max_attempts: int,
                 plant: PlantSource = points_only) -> None:
        self.fleet_id = fleet_id
        self.max_attempts = max_attempts
        self.plant = plant
        self.timeline = Timeline()
        self.statuses: dict[str, DroneStatus] = {}
        self.heard_at: dict[str, float] = {}
        self.tracks: dict[str, Track] = {}
        self.rejections: dict[str, RejectionFact] = {}
        self.known: set[str] = set()
        self._mission_id = ""
        self._part: MissionPart | None = None
        self._silent: set[str] = set()

    # -- inputs -----------------------------------------------------------------------------

    def status(self, msg: DroneStatus, sender: str, now: float) -> None:
        if msg.drone_id != sender:
            return
        self.statuses[sender] = msg
        self.heard_at[sender] = now
        self.known.add(sender)
        self._silent.discard(sender)
        if msg.in_air and _has_position(msg):
            self.tracks.setdefault(sender, Track()).add(msg.lon, msg.lat)

    def membership(self, event: MembershipEvent, now: float) -> None:
        self.known.add(event.peer)
        self.timeline.membership(event, now)

    def facts(self, new: Facts, state: MissionState, now: float) -> None:
        """`new` are the facts that just changed `state` (the knowledge base's on_change)."""
        if state.mission_id != self._mission_id:
            self._mission_id = state.mission_id
            self.rejections.clear()
            self.tracks.clear()
        self.timeline.facts(new, now)
        for rejection in new.rejections:
            self.rejections[rejection.capture_id] = rejection
        self.known.update(d.drone_id for d in new.drones)
        self._part = None

    def note(self, at: float, kind: EventKind, text: str, drone_id: str | None = None) -> None:
        """An event from outside the fleet's messages (the simulation's injected faults)."""
        self.timeline.add(at, kind, text, drone_id)

    def tick(self, heard: Heard, now: float) -> None:
        """Events only time reveals: a split fleet, a drone gone silent."""
        mission, reachable = heard.state.mission_id, heard.reachable
        self.timeline.digests({
            d: s.digest for d, s in self.statuses.items()
            if d in reachable and s.mission_id == mission and mission
        }, now)
        for drone_id in reachable:
            last = self.heard_at.get(drone_id)
            if last is not None and now - last > SILENT_AFTER_S and drone_id not in self._silent:
                self._silent.add(drone_id)
                self.timeline.silent(drone_id, now - last, now)

    # -- outputs ----------------------------------------------------------------------------

    def mission_part(self, state: MissionState) -> MissionPart:
        if self._part is None:
            self._part = _mission_part(state, self.max_attempts, self.plant)
        return self._part

    def drones(self, heard: Heard, now: float) -> tuple[DroneDoc, ...]:
        part = self.mission_part(heard.state)
        ids = sorted(self.known | set(part.routes), key=drone_order_key)
        return tuple(self._drone(d, part, d in heard.reachable, now) for d in ids)

    def _drone(self, drone_id: str, part: MissionPart, reachable: bool, now: float) -> DroneDoc:
        status = self.statuses.get(drone_id)
        heard = self.heard_at.get(drone_id)
        link: Link = "lost" if not reachable else (
            "silent" if heard is None or now - heard > SILENT_AFTER_S else "ok")
        reported = status.state if status else ""
        positioned = status is not None and _has_position(status)
        return DroneDoc(
            id=drone_id,
            lat=status.lat if status and positioned else None,
            lon=status.lon if status and positioned else None,
            alt=status.rel_alt_m if status and positioned else None,
            heading=status.heading_deg if status else None,
            state="lost" if link == "lost" else (reported or "unknown"),
            reported_state=reported, link=link,
            battery=status.battery_pct if status else None,
            work=status.work if status else "",
            in_air=bool(status and status.in_air),
            inspected=status.inspected if status else 0,
            assigned=status.assigned if status else 0,
            rejected=status.rejected if status else 0,
            distance_m=round(status.distance_m, 1) if status else 0.0,
            incarnation=status.incarnation if status else 0,
            retired=part.retired.get(drone_id, ""), heard_at=heard,
        )

    def rejection_docs(self, heard: Heard) -> tuple[RejectionDoc, ...]:
        state, thumbnails = heard.state, heard.thumbnails
        docs = []
        for capture_id, fact in sorted(self.rejections.items(), key=lambda kv: kv[1].at):
            thumb = thumbnails.get(capture_id)
            if thumb is not None and thumb.mission_id != state.mission_id:
                thumb = None
            waypoint = state.waypoints.get(fact.waypoint_id)
            lat, lon = ((thumb.lat, thumb.lon) if thumb else
                        (waypoint.lat, waypoint.lon) if waypoint else (0.0, 0.0))
            docs.append(RejectionDoc(
                capture_id=capture_id, waypoint_id=fact.waypoint_id, drone_id=fact.drone_id,
                at=fact.at, reasons=fact.reasons, lat=lat, lon=lon,
                thumbnail=f"/api/thumbnails/{capture_id}.jpg" if thumb else None,
            ))
        return tuple(docs)

    def track_docs(self) -> dict[str, TrackDoc]:
        return {d: TrackDoc(start=0, points=tuple(t.points)) for d, t in self.tracks.items()}

    def document(self, heard: Heard, now: float, ended: bool = False) -> StateDoc:
        part = self.mission_part(heard.state)
        layers = part.layers
        return StateDoc(
            generated_at=now, fleet_id=self.fleet_id, ended=ended, mission=part.mission,
            plant=PlantDoc(waypoints=part.waypoints, passes=layers.passes, tables=layers.tables),
            progress=part.progress, coverage=coverage_of(part),
            drones=self.drones(heard, now), routes=part.routes, tracks=self.track_docs(),
            rejections=self.rejection_docs(heard), footprints=layers.footprints,
            gaps=layers.gaps, events=self.timeline.recent(RECENT_EVENTS),
        )


def coverage_of(part: MissionPart) -> CoverageDoc:
    if part.layers.coverage is not None:
        return part.layers.coverage
    total = part.progress.total
    return CoverageDoc(kind="points",
                       fraction=round(part.progress.inspected / total, 4) if total else 0.0)


def _mission_part(state: MissionState, max_attempts: int, plant: PlantSource) -> MissionPart:
    spec = state.spec
    statuses = state.statuses(max_attempts)
    layers = plant(state, {s.waypoint_id: s for s in statuses})
    counts = {s: 0 for s in WaypointState}
    waypoints = []
    for status in statuses:
        counts[status.state] += 1
        w = state.waypoints[status.waypoint_id]
        waypoints.append(WaypointDoc(
            id=w.id, lat=w.lat, lon=w.lon, alt_m=w.alt_m, row=w.row, state=status.state.value,
            drone_id=status.drone_id, inspected_by=status.inspected_by,
            rejections=status.rejections, reasons=status.reasons,
        ))
    owners = {s.drone_id for s in statuses if s.drone_id} | set(state.drones())
    routes = {d: tuple(r) for d, r in state.routes(max_attempts, statuses).items()}
    inspected, failed = counts[WaypointState.INSPECTED], counts[WaypointState.FAILED]
    progress = ProgressDoc(
        unit="pass" if any(p.id in state.waypoints for p in layers.passes) else "waypoint",
        total=len(statuses),
        inspected=inspected, failed=failed, assigned=counts[WaypointState.ASSIGNED],
        unassigned=counts[WaypointState.UNASSIGNED], done=inspected + failed,
        rejected_captures=sum(s.rejections for s in statuses),
        auctions=len({a.auction_id for a in state.auctions()}),
    )
    mission = None if spec is None else MissionDoc(
        id=spec.mission_id, name=spec.name, issued_at=spec.issued_at, altitude_m=spec.altitude_m)
    return MissionPart(mission, tuple(waypoints), progress, routes,
                       {d: state.retired(d) for d in owners if state.retired(d)}, layers)


def _has_position(status: DroneStatus) -> bool:
    """The agent reports 0, 0 until its vehicle has a position."""
    return not (status.lat == 0.0 and status.lon == 0.0)


def _metres(a: tuple[float, float], b: tuple[float, float]) -> float:
    """Horizontal distance between two [lon, lat] points."""
    east, north, _ = pymap3d.geodetic2enu(b[1], b[0], 0.0, a[1], a[0], 0.0)
    return float(math.hypot(east, north))
