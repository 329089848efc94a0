"""What each side of a partition believed while it lasted, so the report can count conflicting
assignments honestly instead of guessing them from the merged result.

The merged knowledge base keeps one assignment per waypoint (the highest version), so after
a heal it no longer shows that two sides once held the same waypoint. The launcher's
operator hears every drone on links that bypass the partition, and passes nothing on.
From the split on, every fact it hears also goes into a replica of the side the fact came
from, starting from what the launcher knew at the split. The side is the fact's origin,
not its sender, so facts relayed across after the heal still count for the side that made
them: an inspection (or rejection, failure, drone fact) belongs to its drone's side, an
assignment to the side of the auction that made it — the group holding all the auction's
members (an auction whose members span groups ran on the merged fleet: the resolution,
not a side's claim). Pure: no clock, no I/O.
"""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass, field

from agent.kb.facts import AssignmentFact, Facts, InspectionFact
from agent.kb.state import MissionState
from auction.model import sort_drones


@dataclass
class PartitionLedger:
    """One partition: the groups, a replica per group, and what the sides did."""

    groups: tuple[frozenset[str], ...]
    base: Facts
    split_at: float
    split_mission_s: float
    done_at_split: int
    healed_at: float | None = None
    healed_mission_s: float | None = None
    merged_after_s: float | None = None
    closed: bool = False
    views: list[MissionState] = field(init=False)
    inspections: list[InspectionFact] = field(default_factory=list)
    _members: dict[str, tuple[str, ...]] = field(default_factory=dict)
    _unplaced: dict[str, list[AssignmentFact]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.views = []
        for _ in self.groups:
            view = MissionState()
            view.merge(self.base)
            self.views.append(view)

    def group_of(self, drone_id: str) -> int | None:
        return next((i for i, g in enumerate(self.groups) if drone_id in g), None)

    def _group_of_members(self, members: Collection[str]) -> int | None:
        sides = {self.group_of(m) for m in members}
        if len(sides) != 1:
            return None
        return sides.pop()

    # -- input ------------------------------------------------------------------------------

    def observe(self, facts: Facts) -> None:
        """Put each fact into the replica of the side it came from (nothing once closed)."""
        if self.closed:
            return
        for record in facts.auctions:
            self._members.setdefault(record.auction_id, record.participants)
            for fact in self._unplaced.pop(record.auction_id, []):
                self._place(fact)
        for fact in facts.assignments:
            if fact.auction_id in self._members:
                self._place(fact)
            else:
                self._unplaced.setdefault(fact.auction_id, []).append(fact)
        by_drone: dict[int, Facts] = {}
        for i in range(len(self.groups)):
            own = Facts(
                facts.mission_id,
                inspections=tuple(f for f in facts.inspections if self.group_of(f.drone_id) == i),
                rejections=tuple(f for f in facts.rejections if self.group_of(f.drone_id) == i),
                failures=tuple(f for f in facts.failures if self.group_of(f.drone_id) == i),
                drones=tuple(f for f in facts.drones if self.group_of(f.drone_id) == i),
            )
            if not own.is_empty():
                by_drone[i] = own
        for i, own in by_drone.items():
            new = self.views[i].merge(own)
            self.inspections.extend(new.inspections)

    def _place(self, fact: AssignmentFact) -> None:
        side = self._group_of_members(self._members[fact.auction_id])
        if side is not None:
            self.views[side].merge(Facts(self.views[side].mission_id, assignments=(fact,)))

    def heal(self, at: float, mission_s: float) -> None:
        self.healed_at, self.healed_mission_s = at, mission_s

    def close(self, merged_at: float | None = None) -> None:
        """Stop recording: the sides have merged (`merged_at`), or the mission is over."""
        if self.closed:
            return
        for auction_id, facts in self._unplaced.items():  # records never heard: by initiator
            for fact in facts:
                side = self.group_of(fact.initiator)
                if side is not None:
                    self._members[auction_id] = tuple(self.groups[side])
                    self._place(fact)
        self._unplaced.clear()
        if merged_at is not None and self.healed_at is not None:
            self.merged_after_s = max(0.0, merged_at - self.healed_at)
        self.closed = True

    # -- output -----------------------------------------------------------------------------

    def conflicts(self) -> list[str]:
        """Waypoints that two or more sides each held for one of their own drones."""
        out = []
        for waypoint_id in self.views[0].waypoints:
            claims = set()
            for i, view in enumerate(self.views):
                owner = view.assignment(waypoint_id)
                if owner is not None and owner.drone_id in self.groups[i]:
                    claims.add(owner.drone_id)
            if len(claims) > 1:
                out.append(waypoint_id)
        return out

    def inspected_during(self) -> dict[str, int]:
        """Accepted captures each side made between the split and the heal (or the end)."""
        end = self.healed_at if self.healed_at is not None else float("inf")
        counts = {label(g): 0 for g in self.groups}
        for fact in self.inspections:
            side = self.group_of(fact.drone_id)
            if side is not None and self.split_at <= fact.at <= end:
                counts[label(self.groups[side])] += 1
        return counts

    def summary(self) -> dict[str, object]:
        conflicts = self.conflicts()
        return {
            "groups": [list(sort_drones(g)) for g in self.groups],
            "split_mission_s": round(self.split_mission_s, 1),
            "healed_mission_s": (None if self.healed_mission_s is None
                                 else round(self.healed_mission_s, 1)),
            "done_at_split": self.done_at_split,
            "merge_conflicts": len(conflicts),
            "conflicting_waypoints": conflicts,
            "inspected_during": self.inspected_during(),
            "merged_after_s": (None if self.merged_after_s is None
                               else round(self.merged_after_s, 2)),
        }


def label(group: Collection[str]) -> str:
    return ",".join(sort_drones(group))
