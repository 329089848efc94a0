"""When the sim takes its mission-time prediction: at the first auction the whole live fleet
agreed on, once its assignments have arrived, not at one that left drones out."""

from __future__ import annotations

from agent.kb.facts import AssignmentFact, AuctionRecord, Facts, MissionSpec
from agent.kb.state import MissionState
from fleetsim.runner import whole_fleet_agreed
from ground.pv_layout import pv_plant_layout

SPEC = MissionSpec.create("fleet", "prediction", 1.0, 20.0, tuple(pv_plant_layout(4, seed=2)))
IDS = [t.id for t in SPEC.waypoints]
FLEET = ("1", "2", "3")


def agreed(state: MissionState, epoch: int, members: tuple[str, ...],
           with_assignments: bool = True) -> None:
    aid = f"{epoch}/1/{epoch}"
    record = AuctionRecord(aid, epoch, "1", "start", members, "d" * 64, float(epoch))
    assignments = tuple(AssignmentFact(w, members[i % len(members)], aid, epoch, "1", epoch, i)
                        for i, w in enumerate(IDS)) if with_assignments else ()
    state.merge(Facts(SPEC.mission_id, assignments=assignments, auctions=(record,)))


def test_an_auction_that_left_drones_out_is_not_the_promise() -> None:
    state = MissionState(SPEC)
    assert not whole_fleet_agreed(state, FLEET)
    agreed(state, 1, ("1", "3"))
    assert not whole_fleet_agreed(state, FLEET)
    agreed(state, 2, FLEET, with_assignments=False)  # its record came first
    assert not whole_fleet_agreed(state, FLEET)
    agreed(state, 2, FLEET)
    assert whole_fleet_agreed(state, FLEET)


def test_a_drone_dead_before_the_first_auction_is_not_waited_for() -> None:
    state = MissionState(SPEC)
    agreed(state, 1, ("1", "3"))
    assert whole_fleet_agreed(state, ("1", "3"))
