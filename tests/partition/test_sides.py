"""The simulation's per-side replicas: a merge conflict is a waypoint two sides each held for
one of their own drones; facts count for the side that made them, whoever relayed them."""

from __future__ import annotations

from agent.kb.facts import AssignmentFact, AuctionRecord, Facts, InspectionFact, MissionSpec
from fleetsim.sides import PartitionLedger
from ground.pv_layout import pv_plant_layout

WAYPOINTS = tuple(pv_plant_layout(6, seed=2))
SPEC = MissionSpec.create("sim", "t", 1.0, 20.0, WAYPOINTS)
W = [w.id for w in WAYPOINTS]
A, B = frozenset({"1", "2", "3"}), frozenset({"4", "5"})


def auction(epoch: int, initiator: str, members: tuple[str, ...],
            routes: dict[str, list[str]]) -> tuple[Facts, Facts]:
    """(assignments, record) of one agreed auction, as two separate batches."""
    aid = f"{epoch}-{initiator}"
    facts = tuple(AssignmentFact(w, d, aid, epoch, initiator, 0, i)
                  for d, route in routes.items() for i, w in enumerate(route))
    record = AuctionRecord(aid, epoch, initiator, "r", members, "x", 0.0)
    return Facts(SPEC.mission_id, assignments=facts), Facts(SPEC.mission_id, auctions=(record,))


def ledger() -> PartitionLedger:
    start, record = auction(1, "1", ("1", "2", "3", "4", "5"),
                            {"1": W[:2], "2": W[2:3], "4": W[3:5], "5": W[5:]})
    base = Facts(SPEC.mission_id, spec=SPEC, assignments=start.assignments,
                 auctions=record.auctions)
    return PartitionLedger((A, B), base, split_at=100.0, split_mission_s=50.0, done_at_split=0)


def test_without_reassignments_there_is_no_conflict() -> None:
    book = ledger()
    book.observe(Facts(SPEC.mission_id, inspections=(InspectionFact(W[0], "1", "c", 101.0),)))
    book.close()
    assert book.conflicts() == []
    assert book.inspected_during() == {"1,2,3": 1, "4,5": 0}


def test_a_side_taking_the_other_side_s_work_conflicts_with_its_owners() -> None:
    book = ledger()
    assignments, record = auction(2, "1", ("1", "2", "3"), {"3": W[3:]})
    book.observe(assignments)  # before its record: placed once the record arrives
    assert book.conflicts() == []
    book.observe(record)
    assert book.conflicts() == W[3:]


def test_work_a_side_leaves_alone_is_no_conflict_even_if_the_other_side_takes_it() -> None:
    book = ledger()
    assignments, record = auction(2, "4", ("4", "5"), {"5": W[:2]})
    book.observe(record)
    book.observe(assignments)
    # side A still holds W[0], W[1] for drone 1: a conflict; W[2] held by 2, untouched: none
    assert book.conflicts() == W[:2]


def test_facts_count_for_their_origin_not_the_drone_that_relayed_them() -> None:
    book = ledger()
    book.observe(Facts(SPEC.mission_id, inspections=(InspectionFact(W[4], "5", "c", 102.0),)))
    book.heal(at=110.0, mission_s=60.0)
    later = InspectionFact(W[0], "1", "late", 111.0)  # after the heal: not "during"
    book.observe(Facts(SPEC.mission_id, inspections=(later,)))
    assert book.inspected_during() == {"1,2,3": 0, "4,5": 1}


def test_an_auction_of_the_merged_fleet_is_nobody_s_side() -> None:
    book = ledger()
    assignments, record = auction(3, "1", ("1", "2", "3", "4", "5"), {"3": W[3:]})
    book.observe(record)
    book.observe(assignments)
    assert book.conflicts() == []


def test_assignments_whose_record_never_came_go_to_the_initiator_s_side() -> None:
    book = ledger()
    assignments, _ = auction(2, "4", ("4", "5"), {"4": W[:2]})
    book.observe(assignments)
    book.close(merged_at=None)
    assert book.conflicts() == W[:2]
    book.observe(auction(4, "1", ("1",), {"1": W})[0])  # closed: nothing more is recorded
    assert book.conflicts() == W[:2]


def test_the_summary_reports_the_merge_delay() -> None:
    book = ledger()
    book.heal(at=110.0, mission_s=60.0)
    book.close(merged_at=111.5)
    summary = book.summary()
    assert summary["merged_after_s"] == 1.5
    assert summary["groups"] == [["1", "2", "3"], ["4", "5"]]
    assert summary["merge_conflicts"] == 0
