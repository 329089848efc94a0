"""The mission policy on passes: auctions offer each pass's remaining stretch with both its ends,
a lost drone's partly flown pass leaves only its uncovered stretch to re-auction, a gap
after a failed attempt goes to another drone, participants state the speed pass work is
flown at, and the time a route takes counts passes at their own speed."""

from __future__ import annotations

import pytest

from agent import policy
from agent.kb.facts import CoverageFact, DroneFact, Facts, RejectionFact, agreed_facts
from agent.kb.state import MissionState
from agent.policy import FleetSnapshot, PolicySettings
from agent.work import route_seconds, work_item
from auction.model import Assignment, AuctionId, Participant
from auction.passes import pass_directions
from tests.agent.plans import coverage_mission, small_plan

PLAN = small_plan(rows=3)
SPEC = coverage_mission(PLAN)
SOUTH, NORTH = (p.id for p in PLAN.passes)
CELLS = SPEC.passes[SOUTH].captures
CRUISE = 8.0
HOME = PLAN.frame.to_lonlat([[-40.0, -10.0]])[0]


def me() -> Participant:
    return Participant("1", float(HOME[1]), float(HOME[0]))


def state_with(*batches: Facts) -> MissionState:
    state = MissionState()
    state.merge(Facts(SPEC.mission_id, spec=SPEC,
                      drones=(DroneFact("1", 0), DroneFact("2", 0), DroneFact("3", 0))))
    for batch in batches:
        state.merge(batch)
    return state


def settings(drone: str = "1") -> PolicySettings:
    return PolicySettings(drone_id=drone, grace_s=5.0, speed_m_s=CRUISE)


def given_to(routes: dict[str, tuple[str, ...]], epoch: int = 1) -> Facts:
    assignment = Assignment(AuctionId(epoch, "1", epoch), routes, (), tuple(routes), (),
                            f"d{epoch}", 1, "test")
    return agreed_facts(SPEC.mission_id, assignment, set(SPEC.passes), "1", 1.0)


def covered(pass_id: str, first: int, last: int, drone: str = "3") -> Facts:
    return Facts(SPEC.mission_id, coverage=(
        CoverageFact(pass_id, drone, "f", 1, 1.0, cells=((first, last),)),))


def test_an_auction_offers_each_pass_with_both_its_ends() -> None:
    state = state_with()
    plan = policy.plan_auction(state, FleetSnapshot(me(), frozenset({"2"})), settings())
    assert plan is not None
    by_id = {w.id: w for w in plan.waypoints}
    assert set(by_id) == {SOUTH, NORTH}
    south = by_id[SOUTH]
    (lon0, lat0), (lon1, lat1) = PLAN.pass_ends_lonlat(PLAN.passes[0])
    assert (south.lat, south.lon) == pytest.approx((lat0, lon0), abs=1e-8)
    assert south.end is not None and south.end[:2] == pytest.approx((lat1, lon1), abs=1e-8)


def test_a_lost_drones_partly_flown_pass_leaves_only_its_uncovered_stretch() -> None:
    state = state_with(given_to({"1": (NORTH,), "3": (SOUTH,)}), covered(SOUTH, 0, 6))
    lost = FleetSnapshot(me(), frozenset({"2"}), {"3": 60.0})  # beyond the grace
    assert policy.orphans(state, lost, settings()) == [SOUTH]
    plan = policy.plan_auction(state, lost, settings())
    assert plan is not None
    south = next(w for w in plan.waypoints if w.id == SOUTH)
    assert south == work_item(state, SOUTH)
    points = PLAN.passes[0].capture_points()
    lat, lon = PLAN.frame.to_lonlat(points[7:8])[0][::-1]
    assert (south.lat, south.lon) == pytest.approx((lat, lon), abs=1e-8)  # starts at cell 7


def test_a_gap_left_by_a_failed_attempt_goes_to_another_drone() -> None:
    state = state_with(given_to({"1": (SOUTH,), "2": (NORTH,)}), covered(SOUTH, 0, 4, "1"))
    gap = RejectionFact(SOUTH, "1", "1-f", 2.0, ("motion blur", f"cells 5-10 of {SOUTH}"))
    state.merge(Facts(SPEC.mission_id, rejections=(gap,)))
    trigger = policy.triggers_from_facts(Facts(SPEC.mission_id, rejections=(gap,)), state,
                                         settings(), now=3.0)
    decision = policy.decide(state, FleetSnapshot(me(), frozenset({"2"})), settings(), trigger)
    assert decision.auction is not None
    assert [p.id for p in decision.auction.participants] == ["2"]
    (stretch,) = decision.auction.waypoints
    assert stretch.id == SOUTH and state.remaining_stretch(SOUTH) == (5, CELLS - 1)


def test_participants_state_the_speed_pass_work_is_flown_at() -> None:
    state = state_with()
    speed = policy.participant_speed(state, settings())
    pass_speed = SPEC.passes[SOUTH].speed_m_s
    assert pass_speed < speed < CRUISE
    plan = policy.plan_auction(state, FleetSnapshot(me(), frozenset({"2"})), settings())
    assert plan is not None
    assert {p.speed_m_s for p in plan.participants if p.id == "2"} == {speed}


def test_a_route_takes_its_legs_at_cruise_and_its_passes_at_their_speed() -> None:
    state = state_with()
    home = (float(HOME[1]), float(HOME[0]))
    seconds = route_seconds(state, home, [SOUTH], home, cruise_m_s=CRUISE, hover_s=1.0)
    pass_s = PLAN.passes[0].length_m / SPEC.passes[SOUTH].speed_m_s
    assert seconds > pass_s  # the pass alone, at 1.9 m/s, is most of it
    assert seconds < pass_s + 30.0  # the legs at 8 m/s are a few seconds
    assert not pass_directions((home[0], home[1], 0.0), [work_item(state, SOUTH)])[0]
