"""The facts a knowledge base is made of; each is immutable, hashable and sent as-is to peers.

A mission's work items are points (`Target`) and, in a coverage mission, passes: a Target
(its position is the pass's start, `alt_m` its altitude) with a `PassSpec` of the same id in
`MissionSpec.coverage`. Fields added after the first release (coverage, a target's speed, a
mission's safety volumes and site conditions) are `msgspec.UNSET` when absent and UNSET
fields are not encoded, so a point mission's spec and facts are the same bytes as before
(same mission id, same digests, decodable by drones that predate them).
"""

from __future__ import annotations

import functools
import hashlib
import math
from collections.abc import Collection
from typing import Annotated, Literal

import msgspec
import pymap3d
from msgspec import UNSET, UnsetType

from agent.kb.conditions import SiteConditions
from agent.kb.safety import SafetyVolumes
from auction.model import Assignment, Waypoint, drone_order_key

Id = Annotated[str, msgspec.Meta(min_length=1, max_length=64)]
Latitude = Annotated[float, msgspec.Meta(ge=-90.0, le=90.0)]
UNREACHABLE = "no drone can reach it and return with the battery reserve"
Longitude = Annotated[float, msgspec.Meta(ge=-180.0, le=180.0)]
Positive = Annotated[float, msgspec.Meta(gt=0.0, le=1e6)]
Offset = Annotated[float, msgspec.Meta(ge=-1e4, le=1e4)]
Heading = Annotated[float, msgspec.Meta(ge=0.0, lt=360.0)]
MAX_SPEED_M_S = 25.0
Speed = Annotated[float, msgspec.Meta(gt=0.0, le=MAX_SPEED_M_S)]
MAX_PASS_CAPTURES = 100_000
MAX_ALTITUDE_M = 120.0
"""The ceiling every mission item is held under (usual legal limit above ground)."""
PASS_LENGTH_TOLERANCE_M = 0.5
"""How far a pass's ends may disagree with its captures and spacing (the plan file rounds
positions to the millimetre; this leaves room for any frame's rounding)."""
MAX_CELL_RANGES = 4096


class Fact(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    pass


class Target(Fact, frozen=True):
    """One inspection target of a mission (a panel-row point; the auction sees it as a
    `auction.model.Waypoint`); `alt_m` is metres above home, None = the mission's altitude;
    `speed_m_s` the ground speed of the leg flown to it (UNSET: the drone's cruise speed)."""

    id: Id
    lat: Latitude
    lon: Longitude
    alt_m: float | None = None
    row: str = ""
    speed_m_s: Speed | UnsetType = UNSET

    def to_auction(self, default_alt_m: float = 0.0) -> Waypoint:
        return Waypoint(self.id, self.lat, self.lon,
                               self.alt_m if self.alt_m is not None else default_alt_m)


class PassSpec(Fact, frozen=True, array_like=True):
    """How to fly and judge one pass (the work item `id`, which starts at that Target's
    position at its `alt_m`): its other end, the speed along it, the constant compass
    heading it is flown at whichever way (start to end), a capture every
    `capture_spacing_m` from the start (`captures` of them, the last one at the end), and
    the ground each capture answers for (`band_m` across, left of start to end positive;
    `reach_m` beyond the end captures), as in the plan file (`survey.passes.Pass`)."""

    id: Id
    end_lat: Latitude
    end_lon: Longitude
    speed_m_s: Speed
    heading_deg: Heading
    capture_spacing_m: Positive
    captures: Annotated[int, msgspec.Meta(ge=1, le=MAX_PASS_CAPTURES)]
    band_m: tuple[Annotated[float, msgspec.Meta(ge=-1e4, le=0.0)],
                  Annotated[float, msgspec.Meta(ge=0.0, le=1e4)]]
    reach_m: tuple[Annotated[float, msgspec.Meta(ge=0.0, le=1e4)],
                   Annotated[float, msgspec.Meta(ge=0.0, le=1e4)]]


class CameraSpec(Fact, frozen=True, array_like=True):
    """The camera the plan was made for (`survey.camera.CameraModel`'s keys)."""

    name: Annotated[str, msgspec.Meta(max_length=64)]
    kind: Literal["rgb", "thermal"]
    width_px: Annotated[int, msgspec.Meta(ge=16, le=20_000)]
    height_px: Annotated[int, msgspec.Meta(ge=16, le=20_000)]
    pixel_pitch_um: Annotated[float, msgspec.Meta(ge=0.5, le=100.0)]
    focal_mm: Annotated[float, msgspec.Meta(ge=1.0, le=1000.0)]
    exposure_ms: Annotated[float, msgspec.Meta(ge=0.01, le=100.0)]


class CoverageSpec(Fact, frozen=True):
    """A coverage mission's passes, the camera and ground resolution they were planned for,
    and `origin` [lon, lat] of the local frame the plan was laid in (the passes' cells are
    computed in it, by every drone alike)."""

    origin: tuple[Longitude, Latitude]
    gsd_cm: Positive
    camera: CameraSpec
    passes: tuple[PassSpec, ...]

    def check(self, targets: dict[str, Target]) -> None:
        """Raise ValueError for passes no drone should fly (`targets`: the spec's items)."""
        seen: set[str] = set()
        for p in self.passes:
            if p.id in seen:
                raise ValueError(f"pass {p.id} appears twice")
            seen.add(p.id)
            start = targets.get(p.id)
            if start is None:
                raise ValueError(f"pass {p.id} is not one of the mission's waypoints")
            if start.alt_m is None:
                raise ValueError(f"pass {p.id}: its waypoint has no altitude")
            e, n, _ = pymap3d.geodetic2enu(p.end_lat, p.end_lon, 0.0, start.lat, start.lon, 0.0)
            length = math.hypot(float(e), float(n))
            planned = (p.captures - 1) * p.capture_spacing_m
            if abs(length - planned) > PASS_LENGTH_TOLERANCE_M:
                raise ValueError(f"pass {p.id}: its ends are {length:.2f} m apart, not the "
                                 f"{planned:.2f} m of {p.captures} captures "
                                 f"{p.capture_spacing_m:g} m apart")


class MissionSpec(Fact, frozen=True):
    """What the operator asked for; `mission_id` is a digest of everything else. A coverage
    mission also carries its passes (`coverage`), `safety` the geofence and rally points every
    drone uploads before it flies, `conditions` what the operator measured on site (each
    UNSET, and not encoded, when absent)."""

    mission_id: Id
    fleet_id: Id
    name: str
    issued_at: float
    altitude_m: float
    waypoints: tuple[Target, ...]
    coverage: CoverageSpec | UnsetType = UNSET
    safety: SafetyVolumes | UnsetType = UNSET
    conditions: SiteConditions | UnsetType = UNSET

    @staticmethod
    def create(
        fleet_id: str, name: str, issued_at: float, altitude_m: float,
        waypoints: tuple[Target, ...], *, coverage: CoverageSpec | None = None,
        safety: SafetyVolumes | None = None, conditions: SiteConditions | None = None,
    ) -> MissionSpec:
        plan: CoverageSpec | UnsetType = UNSET if coverage is None else coverage
        volumes: SafetyVolumes | UnsetType = UNSET if safety is None else safety
        measured: SiteConditions | UnsetType = (
            UNSET if conditions is None or not conditions.recorded else conditions)
        return MissionSpec(
            _mission_id(fleet_id, name, issued_at, altitude_m, waypoints, coverage=plan,
                        extras={"safety": volumes, "conditions": measured}),
            fleet_id, name, issued_at, altitude_m, waypoints, plan, volumes, measured)

    @property
    def passes(self) -> dict[str, PassSpec]:
        """The coverage mission's passes by id (empty for a point mission)."""
        if isinstance(self.coverage, UnsetType):
            return {}
        return {p.id: p for p in self.coverage.passes}

    @property
    def volumes(self) -> SafetyVolumes:
        """The safety volumes (empty when the mission has none)."""
        return SafetyVolumes() if isinstance(self.safety, UnsetType) else self.safety

    @property
    def site_conditions(self) -> SiteConditions | None:
        return None if isinstance(self.conditions, UnsetType) else self.conditions

    def is_newer_than(self, other: MissionSpec | None) -> bool:
        if other is None:
            return True
        return (self.issued_at, self.mission_id) > (other.issued_at, other.mission_id)

    def check(self) -> None:
        """Raise ValueError for a spec no drone should fly."""
        if self.mission_id != _mission_id(
            self.fleet_id, self.name, self.issued_at, self.altitude_m, self.waypoints,
            coverage=self.coverage,
            extras={"safety": self.safety, "conditions": self.conditions},
        ):
            raise ValueError("mission_id does not match the mission's content")
        ids = [w.id for w in self.waypoints]
        if len(set(ids)) != len(ids):
            raise ValueError("waypoint ids are not unique")
        if not math.isfinite(self.altitude_m) or not 0 < self.altitude_m <= MAX_ALTITUDE_M:
            raise ValueError(f"altitude_m {self.altitude_m} outside (0, {MAX_ALTITUDE_M:g}]")
        for w in self.waypoints:
            if w.alt_m is not None and not (math.isfinite(w.alt_m)
                                            and 0 < w.alt_m <= MAX_ALTITUDE_M):
                raise ValueError(f"waypoint {w.id}: alt_m {w.alt_m} outside "
                                 f"(0, {MAX_ALTITUDE_M:g}]")
            speed = w.speed_m_s
            if not isinstance(speed, UnsetType) and not (math.isfinite(speed)
                                                         and 0 < speed <= MAX_SPEED_M_S):
                raise ValueError(f"waypoint {w.id}: speed_m_s {speed} outside "
                                 f"(0, {MAX_SPEED_M_S:g}]")
        if not isinstance(self.coverage, UnsetType):
            self.coverage.check({w.id: w for w in self.waypoints})
        self.volumes.check()


def _mission_id(fleet_id: str, name: str, issued_at: float, altitude_m: float,
                waypoints: tuple[Target, ...], *, coverage: CoverageSpec | UnsetType,
                extras: dict[str, object]) -> str:
    """The digest that names a mission: of the first release's tuple for a point mission
    without later fields, with the coverage appended for a coverage mission and each later
    field that is set appended by name."""
    content: tuple[object, ...] = (fleet_id, name, issued_at, altitude_m, waypoints)
    if not isinstance(coverage, UnsetType):
        content = (*content, coverage)
    for key, value in extras.items():
        if not isinstance(value, UnsetType):
            content = (*content, key, value)
    return hashlib.sha256(msgspec.msgpack.encode(content)).hexdigest()[:16]


@functools.total_ordering
class _LowerFirst:
    """Wraps a drone id so that the lower id (in the auction's natural order) ranks higher."""

    __slots__ = ("key",)

    def __init__(self, drone_id: str) -> None:
        self.key = drone_order_key(drone_id)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, _LowerFirst) and self.key == other.key

    def __lt__(self, other: _LowerFirst) -> bool:
        return self.key > other.key

    def __hash__(self) -> int:
        return hash(self.key)


AuctionOrder = tuple[int, _LowerFirst, int]


class AssignmentFact(Fact, frozen=True):
    """Waypoint given to a drone by an auction; the highest version per waypoint is current.

    Auctions order as the auction layer orders them (newer epoch, then lower initiator id,
    then newer stamp); within one auction, drone and route position make the order total.
    """

    waypoint_id: Id
    drone_id: Id
    auction_id: Id
    epoch: Annotated[int, msgspec.Meta(ge=0)]
    initiator: Id
    stamp: Annotated[int, msgspec.Meta(ge=0)]
    seq: Annotated[int, msgspec.Meta(ge=0)]
    revision: Annotated[int, msgspec.Meta(ge=0)] = 0

    def auction_order(self) -> AuctionOrder:
        return (self.epoch, _LowerFirst(self.initiator), self.stamp)

    def version(self) -> tuple[AuctionOrder, int, str, _LowerFirst, int]:
        """`revision` (drones excluded from the auction's view) lets a revised result win."""
        return (self.auction_order(), self.revision, self.auction_id, _LowerFirst(self.drone_id),
                -self.seq)


class InspectionFact(Fact, frozen=True):
    """A capture of the waypoint that passed the quality check: never undone."""

    waypoint_id: Id
    drone_id: Id
    capture_id: Id
    at: float
    scores: tuple[tuple[str, float], ...] = ()


class RejectionFact(Fact, frozen=True):
    """A capture of the waypoint that failed the quality check, with the checker's reasons."""

    waypoint_id: Id
    drone_id: Id
    capture_id: Id
    at: float
    reasons: tuple[str, ...] = ()


CellRange = tuple[Annotated[int, msgspec.Meta(ge=0, lt=MAX_PASS_CAPTURES)],
                  Annotated[int, msgspec.Meta(ge=0, lt=MAX_PASS_CAPTURES)]]


class CoverageFact(Fact, frozen=True):
    """What one flight of a pass (`flight`, by `drone_id`) has covered so far: the pass's
    capture cells inside the union of its accepted frames' footprints (`cells`), and the
    capture points it shot an accepted frame at (`shots`), each as inclusive index ranges.
    A flight restates its whole coverage each time (every few frames and at its end) with a
    higher `seq`; the highest per (pass, drone, flight) is current (`MissionState`), so the
    knowledge base holds one fact per flight, not one per frame."""

    waypoint_id: Id
    drone_id: Id
    flight: Id
    seq: Annotated[int, msgspec.Meta(ge=0)]
    at: float
    cells: Annotated[tuple[CellRange, ...], msgspec.Meta(max_length=MAX_CELL_RANGES)] = ()
    shots: Annotated[tuple[CellRange, ...], msgspec.Meta(max_length=MAX_CELL_RANGES)] = ()

    def key(self) -> tuple[str, str, str]:
        return (self.waypoint_id, self.drone_id, self.flight)

    def version(self) -> tuple[int, bytes]:
        return (self.seq, msgspec.msgpack.encode(self))


class FailureFact(Fact, frozen=True):
    """The waypoint is given up on (attempts exhausted, unreachable...), with why."""

    waypoint_id: Id
    drone_id: Id
    at: float
    reason: str


class AuctionRecord(Fact, frozen=True):
    """A converged auction: its version, why it ran, who took part and the agreed digest."""

    auction_id: Id
    epoch: Annotated[int, msgspec.Meta(ge=0)]
    initiator: Id
    reason: str
    participants: tuple[str, ...]
    digest: str
    at: float


class DroneFact(Fact, frozen=True):
    """A drone incarnation seen in the mission; `retired` says why it left (empty: active)."""

    drone_id: Id
    incarnation: Annotated[int, msgspec.Meta(ge=0)]
    retired: str = ""


FACT_KINDS = ("assignments", "inspections", "rejections", "failures", "auctions", "drones",
              "coverage")
"""The kinds of facts a batch holds, in the order they are stored and sent."""


class Facts(Fact, frozen=True):
    """A batch of facts about one mission: the unit of merge, persistence and anti-entropy."""

    mission_id: str
    spec: MissionSpec | None = None
    assignments: tuple[AssignmentFact, ...] = ()
    inspections: tuple[InspectionFact, ...] = ()
    rejections: tuple[RejectionFact, ...] = ()
    failures: tuple[FailureFact, ...] = ()
    auctions: tuple[AuctionRecord, ...] = ()
    drones: tuple[DroneFact, ...] = ()
    coverage: tuple[CoverageFact, ...] | UnsetType = UNSET

    @property
    def covered(self) -> tuple[CoverageFact, ...]:
        """The coverage facts (none when the field is unset)."""
        return () if isinstance(self.coverage, UnsetType) else self.coverage

    def of_kind(self, kind: str) -> tuple[Fact, ...]:
        """The facts of one of FACT_KINDS."""
        facts: tuple[Fact, ...] = self.covered if kind == "coverage" else getattr(self, kind)
        return facts

    def is_empty(self) -> bool:
        return self.spec is None and not any(
            (self.assignments, self.inspections, self.rejections, self.failures,
             self.auctions, self.drones, self.covered)
        )

    def check(self) -> None:
        """Raise ValueError for facts that must not enter a knowledge base."""
        if self.spec is not None:
            if self.spec.mission_id != self.mission_id:
                raise ValueError("spec belongs to another mission")
            self.spec.check()
        times = [f.at for f in self.inspections] + [f.at for f in self.rejections]
        times += [f.at for f in self.failures] + [a.at for a in self.auctions]
        times += [c.at for c in self.covered]
        for fact in self.covered:
            for first, last in (*fact.cells, *fact.shots):
                if first > last:
                    raise ValueError(f"coverage of {fact.waypoint_id}: range {first}..{last}")
        if not all(math.isfinite(t) for t in times):
            raise ValueError("a fact carries a non-finite time")
        for insp in self.inspections:
            if any(not math.isfinite(v) for _, v in insp.scores):
                raise ValueError(f"inspection {insp.capture_id}: non-finite score")


def agreed_facts(mission_id: str, assignment: Assignment, known: Collection[str],
                 recorder: str, at: float) -> Facts:
    """What an agreed auction leaves in a knowledge base: each route as AssignmentFacts (in
    visit order), the work no member could take as failures (by `recorder`, at `at`), and
    the auction's record. Work the mission does not `know` is left out."""
    aid = assignment.auction_id
    revision = len(assignment.excluded)
    assignments = tuple(
        AssignmentFact(w, drone, str(aid), aid.epoch, aid.initiator, aid.stamp, seq, revision)
        for drone, route in assignment.routes.items() for seq, w in enumerate(route)
        if w in known
    )
    failures = tuple(FailureFact(w, recorder, at, UNREACHABLE)
                     for w in assignment.unassigned if w in known)
    # Every member writes this same record: it holds nothing that differs between them.
    record = AuctionRecord(str(aid), aid.epoch, aid.initiator, assignment.reason,
                           assignment.members, assignment.digest, aid.stamp / 1000)
    return Facts(mission_id, assignments=assignments, failures=failures, auctions=(record,))
