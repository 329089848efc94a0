"""The live view's timeline, derived from what an operator already hears: membership changes,
new facts of the mission state (auctions with their reason, hand-offs, restarts, rejections,
failures) and the knowledge-base digests in the drones' statuses (a fleet whose digests stay
apart is split; one digest again is a merge). Sans-IO: inputs carry their time."""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable, Mapping

from agent.kb.facts import Facts
from ground.web.schema import EventDoc, EventKind
from swarmlink import MembershipEvent

MAX_EVENTS = 500
SPLIT_AFTER_S = 3.0
"""Digests that differ this long (wall seconds, every reachable drone reporting) are a split
rather than a fact still travelling: statuses come about once a second."""


class Timeline:
    """Events, oldest first, at most MAX_EVENTS; `seq` numbers them from 1."""

    def __init__(self, max_events: int = MAX_EVENTS) -> None:
        self.events: deque[EventDoc] = deque(maxlen=max_events)
        self.seq = 0
        self._seen: set[str] = set()
        self._lost: set[str] = set()
        self._incarnations: dict[str, int] = {}
        self._apart_since: float | None = None
        self._split_groups: tuple[tuple[str, ...], ...] | None = None

    def add(self, at: float, kind: EventKind, text: str, drone_id: str | None = None) -> None:
        self.seq += 1
        self.events.append(EventDoc(seq=self.seq, at=at, kind=kind, text=text,
                                    drone_id=drone_id))

    def since(self, seq: int) -> tuple[EventDoc, ...]:
        """Events numbered above `seq`."""
        return tuple(e for e in self.events if e.seq > seq)

    def recent(self, count: int) -> tuple[EventDoc, ...]:
        return tuple(self.events)[-count:]

    # -- inputs -----------------------------------------------------------------------------

    def membership(self, event: MembershipEvent, at: float) -> None:
        peer = event.peer
        if event.kind == "lost":
            self._lost.add(peer)
            self.add(at, "lost", f"drone {peer} lost: its liveliness is gone", peer)
        elif peer in self._lost:
            self._lost.discard(peer)
            self.add(at, "rejoined", f"drone {peer} reachable again", peer)
        elif peer not in self._seen:
            self.add(at, "joined", f"drone {peer} joined", peer)
        self._seen.add(peer)

    def facts(self, new: Facts, at: float) -> None:
        """Events for the facts that just changed the mission state (each fact once)."""
        if new.spec is not None:
            spec = new.spec
            self.add(spec.issued_at, "mission",
                     f"mission {spec.name!r} issued: {len(spec.waypoints)} waypoints")
        for record in sorted(new.auctions, key=lambda a: a.at):
            members = ", ".join(record.participants)
            self.add(record.at, "auction",
                     f"auction {record.epoch} by {record.initiator} ({record.reason}): "
                     f"work shared among {members or 'no drone'}", record.initiator)
        if new.spec is not None:
            self._incarnations.clear()
        for drone in sorted(new.drones, key=lambda d: d.incarnation):
            known = self._incarnations.get(drone.drone_id)
            if drone.retired:
                self.add(at, "handoff",
                         f"drone {drone.drone_id} hands its work off: {drone.retired}",
                         drone.drone_id)
            elif known is not None and drone.incarnation > known:
                self.add(at, "restart",
                         f"drone {drone.drone_id} restarted (incarnation {drone.incarnation})",
                         drone.drone_id)
            self._incarnations[drone.drone_id] = max(known or 0, drone.incarnation)
        for rejection in sorted(new.rejections, key=lambda r: r.at):
            self.add(rejection.at, "rejected",
                     f"capture of {rejection.waypoint_id} by {rejection.drone_id} rejected: "
                     f"{'; '.join(rejection.reasons) or 'no reason given'}", rejection.drone_id)
        for failure in sorted(new.failures, key=lambda f: f.at):
            self.add(failure.at, "failed",
                     f"waypoint {failure.waypoint_id} given up: {failure.reason}",
                     failure.drone_id)

    def digests(self, digests: Mapping[str, str], at: float) -> None:
        """The latest digest each reachable drone of the mission reports."""
        groups = _groups(digests.items())
        if len(groups) <= 1:
            self._apart_since = None
            if self._split_groups is not None and groups:
                self._split_groups = None
                self.add(at, "merged",
                         f"knowledge merged: one state across drones {', '.join(groups[0])}")
            return
        if self._apart_since is None:
            self._apart_since = at
        if self._split_groups is None and at - self._apart_since >= SPLIT_AFTER_S:
            self._split_groups = groups
            self.add(at, "split", "fleet split: the knowledge differs between "
                     + " | ".join(",".join(g) for g in groups))

    def silent(self, drone_id: str, seconds: float, at: float) -> None:
        self.add(at, "silent", f"drone {drone_id} reachable but silent for {seconds:.0f} s",
                 drone_id)


def _groups(items: Iterable[tuple[str, str]]) -> tuple[tuple[str, ...], ...]:
    by_digest: dict[str, list[str]] = {}
    for drone, digest in items:
        if digest:
            by_digest.setdefault(digest, []).append(drone)
    return tuple(sorted(tuple(sorted(g)) for g in by_digest.values()))
