"""The facts a knowledge base is made of; each is immutable, hashable and sent as-is to peers."""

from __future__ import annotations

import functools
import hashlib
import math
from collections.abc import Collection
from typing import Annotated

import msgspec

from auction.model import Assignment, Waypoint, drone_order_key

Id = Annotated[str, msgspec.Meta(min_length=1, max_length=64)]
Latitude = Annotated[float, msgspec.Meta(ge=-90.0, le=90.0)]
UNREACHABLE = "no drone can reach it and return with the battery reserve"
Longitude = Annotated[float, msgspec.Meta(ge=-180.0, le=180.0)]


class Fact(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    pass


class Target(Fact, frozen=True):
    """One inspection target of a mission (a panel-row point; the auction sees it as a
    `auction.model.Waypoint`); `alt_m` is metres above home, None = the mission's altitude."""

    id: Id
    lat: Latitude
    lon: Longitude
    alt_m: float | None = None
    row: str = ""

    def to_auction(self, default_alt_m: float = 0.0) -> Waypoint:
        return Waypoint(self.id, self.lat, self.lon,
                               self.alt_m if self.alt_m is not None else default_alt_m)


class MissionSpec(Fact, frozen=True):
    """What the operator asked for; `mission_id` is a digest of everything else."""

    mission_id: Id
    fleet_id: Id
    name: str
    issued_at: float
    altitude_m: float
    waypoints: tuple[Target, ...]

    @staticmethod
    def create(
        fleet_id: str, name: str, issued_at: float, altitude_m: float,
        waypoints: tuple[Target, ...],
    ) -> MissionSpec:
        body = msgspec.msgpack.encode((fleet_id, name, issued_at, altitude_m, waypoints))
        mission_id = hashlib.sha256(body).hexdigest()[:16]
        return MissionSpec(mission_id, fleet_id, name, issued_at, altitude_m, waypoints)

    def is_newer_than(self, other: MissionSpec | None) -> bool:
        if other is None:
            return True
        return (self.issued_at, self.mission_id) > (other.issued_at, other.mission_id)

    def check(self) -> None:
        """Raise ValueError for a spec no drone should fly."""
        if self.mission_id != MissionSpec.create(
            self.fleet_id, self.name, self.issued_at, self.altitude_m, self.waypoints
        ).mission_id:
            raise ValueError("mission_id does not match the mission's content")
        ids = [w.id for w in self.waypoints]
        if len(set(ids)) != len(ids):
            raise ValueError("waypoint ids are not unique")
        if not math.isfinite(self.altitude_m) or not 0 < self.altitude_m <= 120:
            raise ValueError(f"altitude_m {self.altitude_m} outside (0, 120]")
        for w in self.waypoints:
            if w.alt_m is not None and not (math.isfinite(w.alt_m) and 0 < w.alt_m <= 120):
                raise ValueError(f"waypoint {w.id}: alt_m {w.alt_m} outside (0, 120]")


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

    def is_empty(self) -> bool:
        return self.spec is None and not any(
            (self.assignments, self.inspections, self.rejections, self.failures,
             self.auctions, self.drones)
        )

    def check(self) -> None:
        """Raise ValueError for facts that must not enter a knowledge base."""
        if self.spec is not None:
            if self.spec.mission_id != self.mission_id:
                raise ValueError("spec belongs to another mission")
            self.spec.check()
        times = [f.at for f in self.inspections] + [f.at for f in self.rejections]
        times += [f.at for f in self.failures] + [a.at for a in self.auctions]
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
