"""Mission state as a join-semilattice: two drones' states merge in any order to the same result.

The state is a set of immutable facts (agent/kb/facts.py) under one mission.
Inspections, rejections, failures, auction records and drone incarnations are
grow-only sets; an assignment is a register per waypoint where the highest
version wins, and so is a pass flight's coverage (per pass, drone and flight:
each restates all it covered, so the highest holds the rest). The join is
therefore commutative, associative and idempotent, and nothing a drone learned —
above all an accepted capture — is ever undone. A newer mission spec (operator
re-issue) supersedes the older mission whole.

A pass is inspected when the union of its flights' covered cells is every cell;
until then its remaining work is the stretch from its first to its last uncovered
cell (`remaining_stretch`), derived from the merged facts alone, so every drone
agrees on it while assignments stay keyed by the pass.

Everything here is pure: no clock, no I/O. `merge` returns exactly the facts
that were new, so callers persist and broadcast only what changed.
"""

from __future__ import annotations

import enum
import functools
import hashlib
import zlib
from collections.abc import Iterable
from dataclasses import dataclass
from typing import TypeVar

import msgspec
from msgspec import UNSET

from agent.kb.facts import (
    AssignmentFact,
    AuctionOrder,
    AuctionRecord,
    CoverageFact,
    DroneFact,
    Facts,
    FailureFact,
    InspectionFact,
    MissionSpec,
    PassSpec,
    RejectionFact,
    Target,
)

T = TypeVar("T")
S = TypeVar("S", bound=msgspec.Struct)

BUCKETS = 16
META_BUCKET = "meta"
BUCKET_NAMES = (META_BUCKET, *(str(i) for i in range(BUCKETS)))


class WaypointState(enum.StrEnum):
    UNASSIGNED = "unassigned"
    ASSIGNED = "assigned"
    INSPECTED = "inspected"
    FAILED = "failed"


@dataclass(frozen=True, slots=True)
class WaypointStatus:
    waypoint_id: str
    state: WaypointState
    drone_id: str | None = None
    auction_id: str | None = None
    inspected_by: tuple[str, ...] = ()
    rejections: int = 0
    reasons: tuple[str, ...] = ()
    cells: int = 0
    cells_covered: int = 0


@functools.lru_cache(maxsize=1 << 16)
def bucket_of(waypoint_id: str) -> str:
    return str(zlib.crc32(waypoint_id.encode()) % BUCKETS)


class MissionState:
    """The merged knowledge of one mission."""

    def __init__(self, spec: MissionSpec | None = None) -> None:
        self._reset(spec)

    def _reset(self, spec: MissionSpec | None) -> None:
        self.spec = spec
        self.waypoints: dict[str, Target] = {w.id: w for w in spec.waypoints} if spec else {}
        self.passes: dict[str, PassSpec] = spec.passes if spec else {}
        self._assignments: dict[str, AssignmentFact] = {}
        self._coverage: dict[str, dict[tuple[str, str, str], CoverageFact]] = {}
        self._covered: dict[str, frozenset[int]] = {}
        self._inspections: dict[str, set[InspectionFact]] = {}
        self._rejections: dict[str, set[RejectionFact]] = {}
        self._failures: dict[str, set[FailureFact]] = {}
        self._auctions: set[AuctionRecord] = set()
        self._drones: set[DroneFact] = set()
        self._members: dict[str, list[str]] = {}
        for waypoint_id in self.waypoints:
            self._members.setdefault(bucket_of(waypoint_id), []).append(waypoint_id)
        self._whole: str | None = None
        self._buckets: dict[str, str] = {}  # bucket digests still valid; the rest are stale

    @property
    def mission_id(self) -> str:
        return self.spec.mission_id if self.spec else ""

    # -- the join ---------------------------------------------------------------------------

    def merge(self, facts: Facts) -> Facts:
        """Join `facts` into this state; returns the facts that changed it (empty if none)."""
        new_spec: MissionSpec | None = None
        if facts.spec is not None and facts.spec.is_newer_than(self.spec):
            self._reset(facts.spec)
            new_spec = facts.spec
        if facts.mission_id != self.mission_id or self.spec is None:
            return Facts(mission_id=self.mission_id, spec=new_spec)
        known = self.waypoints
        assignments = [a for a in facts.assignments if a.waypoint_id in known and self._assign(a)]
        inspections = [
            f for f in facts.inspections
            if f.waypoint_id in known and _add(self._inspections, f.waypoint_id, f)
        ]
        rejections = [
            f for f in facts.rejections
            if f.waypoint_id in known and _add(self._rejections, f.waypoint_id, f)
        ]
        failures = [
            f for f in facts.failures
            if f.waypoint_id in known and _add(self._failures, f.waypoint_id, f)
        ]
        auctions = [a for a in facts.auctions if _add_to_set(self._auctions, a)]
        drones = [d for d in facts.drones if _add_to_set(self._drones, d)]
        coverage = [c for c in facts.covered if c.waypoint_id in self.passes and self._cover(c)]
        changed = Facts(
            mission_id=self.mission_id, spec=new_spec,
            assignments=tuple(assignments), inspections=tuple(inspections),
            rejections=tuple(rejections), failures=tuple(failures),
            auctions=tuple(auctions), drones=tuple(drones),
            coverage=tuple(coverage) if coverage else UNSET,
        )
        if not changed.is_empty():
            self._whole = None
            if new_spec is not None or auctions or drones:
                self._buckets.pop(META_BUCKET, None)
            touched = ([a.waypoint_id for a in assignments] + [f.waypoint_id for f in inspections]
                       + [f.waypoint_id for f in rejections] + [f.waypoint_id for f in failures]
                       + [c.waypoint_id for c in coverage])
            for waypoint_id in touched:
                self._buckets.pop(bucket_of(waypoint_id), None)
        return changed

    def _assign(self, fact: AssignmentFact) -> bool:
        current = self._assignments.get(fact.waypoint_id)
        if current is not None and current.version() >= fact.version():
            return False
        self._assignments[fact.waypoint_id] = fact
        return True

    def _cover(self, fact: CoverageFact) -> bool:
        flights = self._coverage.setdefault(fact.waypoint_id, {})
        current = flights.get(fact.key())
        if current is not None and current.version() >= fact.version():
            return False
        flights[fact.key()] = fact
        captures = self.passes[fact.waypoint_id].captures
        self._covered[fact.waypoint_id] = frozenset(
            k for f in flights.values() for first, last in f.cells
            for k in range(first, min(last, captures - 1) + 1))
        return True

    # -- reading it back --------------------------------------------------------------------

    def facts(self, buckets: Iterable[str] | None = None) -> Facts:
        """All facts (or those of the named anti-entropy buckets), in canonical order."""
        if buckets is None:
            ids: Iterable[str] = self.waypoints
            meta = True
        else:
            wanted = set(buckets)
            ids = [w for b in sorted(wanted) for w in self._members.get(b, ())]
            meta = META_BUCKET in wanted
        ids = list(ids)
        flights = self._coverage
        return Facts(
            mission_id=self.mission_id,
            spec=self.spec if meta else None,
            assignments=tuple(sorted(
                (self._assignments[w] for w in ids if w in self._assignments), key=_canon)),
            inspections=_sorted_values(self._inspections, ids),
            rejections=_sorted_values(self._rejections, ids),
            failures=_sorted_values(self._failures, ids),
            auctions=tuple(sorted(self._auctions, key=_canon)) if meta else (),
            drones=tuple(sorted(self._drones, key=_canon)) if meta else (),
            coverage=tuple(sorted((f for w in ids for f in flights.get(w, {}).values()),
                                  key=_canon)) or UNSET,
        )

    def digest(self) -> str:
        """A digest of the whole state: equal digests mean equal knowledge."""
        if self._whole is None:
            self._whole = hashlib.sha256(msgspec.msgpack.encode(self.facts())).hexdigest()[:32]
        return self._whole

    def bucket_digests(self) -> dict[str, str]:
        """Digest per anti-entropy bucket, so peers exchange only the buckets that differ.
        Only the buckets a merge changed are computed again (peers ask every few seconds)."""
        for name in BUCKET_NAMES:
            if name not in self._buckets:
                self._buckets[name] = hashlib.sha256(
                    msgspec.msgpack.encode(self.facts([name]))).hexdigest()[:16]
        return {name: self._buckets[name] for name in BUCKET_NAMES}

    def status(self, waypoint_id: str, max_attempts: int) -> WaypointStatus:
        """Where one waypoint stands; `max_attempts` rejections make it failed."""
        inspections = self._inspections.get(waypoint_id, set())
        rejections = self._rejections.get(waypoint_id, set())
        failures = self._failures.get(waypoint_id, set())
        assignment = self._assignments.get(waypoint_id)
        planned = self.passes.get(waypoint_id)
        covered = len(self._covered.get(waypoint_id, ())) if planned else 0
        if inspections or (planned is not None and covered >= planned.captures):
            state = WaypointState.INSPECTED
        elif failures or len(rejections) >= max_attempts:
            state = WaypointState.FAILED
        elif assignment is not None:
            state = WaypointState.ASSIGNED
        else:
            state = WaypointState.UNASSIGNED
        reasons = {r for f in rejections for r in f.reasons} | {f.reason for f in failures}
        return WaypointStatus(
            waypoint_id=waypoint_id,
            state=state,
            drone_id=assignment.drone_id if assignment else None,
            auction_id=assignment.auction_id if assignment else None,
            inspected_by=tuple(sorted({i.drone_id for i in inspections} | {
                f.drone_id for f in self._coverage.get(waypoint_id, {}).values() if f.cells})),
            rejections=len(rejections),
            reasons=tuple(sorted(reasons)),
            cells=planned.captures if planned else 0,
            cells_covered=covered,
        )

    def statuses(self, max_attempts: int) -> list[WaypointStatus]:
        """Every waypoint's status, in mission order."""
        return [self.status(w, max_attempts) for w in self.waypoints]

    def is_done(self, waypoint_id: str, max_attempts: int) -> bool:
        """Inspected with an accepted capture, or given up on."""
        return self.status(waypoint_id, max_attempts).state in (
            WaypointState.INSPECTED, WaypointState.FAILED
        )

    def remaining(self, max_attempts: int) -> list[str]:
        """Waypoints still to inspect, in mission order."""
        return [w for w in self.waypoints if not self.is_done(w, max_attempts)]

    def assignment(self, waypoint_id: str) -> AssignmentFact | None:
        return self._assignments.get(waypoint_id)

    def route_of(self, drone_id: str, max_attempts: int) -> list[str]:
        """The drone's waypoints still to do, in the order its auctions gave them."""
        mine = [
            a for w, a in self._assignments.items()
            if a.drone_id == drone_id and not self.is_done(w, max_attempts)
        ]
        mine.sort(key=_route_order)
        return [a.waypoint_id for a in mine]

    def routes(self, max_attempts: int,
               statuses: Iterable[WaypointStatus] | None = None) -> dict[str, list[str]]:
        """Every drone's `route_of` at once; `statuses` are `self.statuses(max_attempts)`
        when the caller has them already."""
        if statuses is None:
            statuses = self.statuses(max_attempts)
        todo = sorted((self._assignments[s.waypoint_id] for s in statuses
                       if s.state is WaypointState.ASSIGNED), key=_route_order)
        routes: dict[str, list[str]] = {}
        for a in todo:
            routes.setdefault(a.drone_id, []).append(a.waypoint_id)
        return routes

    def covered_cells(self, waypoint_id: str) -> frozenset[int]:
        """The cells of a pass its flights' accepted frames cover (empty for a point)."""
        return self._covered.get(waypoint_id, frozenset())

    def remaining_stretch(self, waypoint_id: str) -> tuple[int, int] | None:
        """(first, last) uncovered cell of a pass: the stretch still to fly; None when the
        pass is covered, or for a point."""
        planned = self.passes.get(waypoint_id)
        if planned is None:
            return None
        covered = self.covered_cells(waypoint_id)
        missing = [k for k in range(planned.captures) if k not in covered]
        return (missing[0], missing[-1]) if missing else None

    def coverage(self, waypoint_id: str) -> tuple[CoverageFact, ...]:
        """The current coverage fact of each flight of a pass, in canonical order."""
        return tuple(sorted(self._coverage.get(waypoint_id, {}).values(), key=_canon))

    def inspections(self, waypoint_id: str) -> frozenset[InspectionFact]:
        return frozenset(self._inspections.get(waypoint_id, ()))

    def rejections(self, waypoint_id: str) -> frozenset[RejectionFact]:
        return frozenset(self._rejections.get(waypoint_id, ()))

    def auctions(self) -> frozenset[AuctionRecord]:
        return frozenset(self._auctions)

    def max_epoch(self) -> int:
        """The highest auction epoch known: a new auction takes the next one."""
        epochs = [a.epoch for a in self._auctions] + [a.epoch for a in self._assignments.values()]
        return max(epochs, default=0)

    def incarnation(self, drone_id: str) -> int:
        """The latest incarnation of the drone seen in this mission (-1: never seen)."""
        return max((d.incarnation for d in self._drones if d.drone_id == drone_id), default=-1)

    def retired(self, drone_id: str) -> str:
        """Why the drone's latest incarnation left the mission; empty while it is active."""
        latest = self.incarnation(drone_id)
        reasons = sorted(
            d.retired for d in self._drones
            if d.drone_id == drone_id and d.incarnation == latest and d.retired
        )
        return reasons[0] if reasons else ""

    def was_retired(self, drone_id: str) -> bool:
        """Did an earlier incarnation of the drone leave the mission?"""
        latest = self.incarnation(drone_id)
        return any(d.drone_id == drone_id and d.incarnation < latest and d.retired
                   for d in self._drones)

    def drones(self) -> list[str]:
        return sorted({d.drone_id for d in self._drones})


def _route_order(a: AssignmentFact) -> tuple[AuctionOrder, int]:
    return (a.auction_order(), a.seq)


def _canon(fact: msgspec.Struct) -> bytes:
    return msgspec.msgpack.encode(fact)


def _add(index: dict[str, set[T]], key: str, fact: T) -> bool:
    bucket = index.setdefault(key, set())
    if fact in bucket:
        return False
    bucket.add(fact)
    return True


def _add_to_set(items: set[T], fact: T) -> bool:
    if fact in items:
        return False
    items.add(fact)
    return True


def _sorted_values(index: dict[str, set[S]], ids: Iterable[str]) -> tuple[S, ...]:
    return tuple(sorted((f for w in ids for f in index.get(w, ())), key=_canon))
