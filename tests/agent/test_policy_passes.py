"""The mission policy on passes: auctions offer each pass's remaining stretch with both its ends,
a lost drone's partly flown pass leaves only its uncovered stretch to re-auction, a gap
after a failed attempt goes to another drone, participants state the speed pass work is
flown at, and the time a route takes counts passes at their own speed."""

from __future__ import annotations

import numpy as np
import pytest

from agent import policy
from agent.kb.facts import CoverageFact, DroneFact, Facts, RejectionFact, agreed_facts
from agent.kb.state import MissionState
from agent.policy import FleetSnapshot, PolicySettings
from agent.work import RUN_UP_M, route_seconds, work_item, work_items
from auction.geo import LocalFrame
from auction.model import Assignment, AuctionId, Participant
from auction.passes import flown_path, pass_directions, route_length_m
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


def run_up_ends(first: int, last: int) -> tuple[tuple[float, float], tuple[float, float]]:
    """(lat, lon) of where the drone starts its run-up into captures first..last of SOUTH,
    from either side."""
    south = PLAN.passes[0]
    points = south.capture_points()
    ends = PLAN.frame.to_lonlat([points[first] - RUN_UP_M * south.direction,
                                 points[last] + RUN_UP_M * south.direction])
    return (float(ends[0, 1]), float(ends[0, 0])), (float(ends[1, 1]), float(ends[1, 0]))


def test_an_auction_offers_each_pass_with_both_its_ends() -> None:
    state = state_with()
    plan = policy.plan_auction(state, FleetSnapshot(me(), frozenset({"2"})), settings())
    assert plan is not None
    by_id = {w.id: w for w in plan.waypoints}
    assert set(by_id) == {SOUTH, NORTH}
    south = by_id[SOUTH]
    start, end = run_up_ends(0, CELLS - 1)
    assert (south.lat, south.lon) == pytest.approx(start, abs=1e-8)
    assert south.end is not None and south.end[:2] == pytest.approx(end, abs=1e-8)


def test_a_lost_drones_partly_flown_pass_leaves_only_its_uncovered_stretch() -> None:
    state = state_with(given_to({"1": (NORTH,), "3": (SOUTH,)}), covered(SOUTH, 0, 6))
    lost = FleetSnapshot(me(), frozenset({"2"}), {"3": 60.0})  # beyond the grace
    assert policy.orphans(state, lost, settings()) == [SOUTH]
    plan = policy.plan_auction(state, lost, settings())
    assert plan is not None
    south = next(w for w in plan.waypoints if w.id == SOUTH)
    assert south == work_item(state, SOUTH)
    start, _ = run_up_ends(7, CELLS - 1)
    assert (south.lat, south.lon) == pytest.approx(start, abs=1e-8)  # the run-up into cell 7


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


def test_participants_promise_no_more_than_the_executor_flies() -> None:
    state = state_with()
    terms = policy.participant_terms(state, settings())
    assert terms.speed_m_s == SPEC.passes[SOUTH].speed_m_s  # passes priced as flown
    assert terms.reserve_pct > settings().reserve_pct  # and the landing margin kept
    plan = policy.plan_auction(state, FleetSnapshot(me(), frozenset({"2"})), settings())
    assert plan is not None
    two = next(p for p in plan.participants if p.id == "2")
    assert (two.speed_m_s, two.reserve_pct) == (terms.speed_m_s, terms.reserve_pct)
    home = (float(HOME[1]), float(HOME[0]))
    for route in ([SOUTH], [SOUTH, NORTH], [NORTH, SOUTH]):
        items = work_items(state, route)
        start = (home[0], home[1], 0.0)
        metres = route_length_m(LocalFrame(*start), start, items) + float(np.linalg.norm(
            LocalFrame(*start).to_enu([home[0]], [home[1]], [0.0])[0]
            - flown_path(LocalFrame(*start), start, items)[-1]))
        promised_s = metres / terms.speed_m_s
        flown_s = route_seconds(state, home, route, home, cruise_m_s=CRUISE, hover_s=1.0)
        assert promised_s >= flown_s  # what the auction prices covers what is flown


def test_a_route_takes_its_legs_at_cruise_and_its_passes_at_their_speed() -> None:
    state = state_with()
    home = (float(HOME[1]), float(HOME[0]))
    seconds = route_seconds(state, home, [SOUTH], home, cruise_m_s=CRUISE, hover_s=1.0)
    pass_s = PLAN.passes[0].length_m / SPEC.passes[SOUTH].speed_m_s
    assert seconds > pass_s  # the pass alone, at 1.9 m/s, is most of it
    assert seconds < pass_s + 30.0  # the legs at 8 m/s are a few seconds
    assert not pass_directions((home[0], home[1], 0.0), [work_item(state, SOUTH)])[0]
