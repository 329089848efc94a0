"""The mission policy with battery swaps: a participant's range is many batteries, so a route
longer than one battery is assigned (the executor flies it in sorties); a drone back from a
planned swap asks for no auction, one that came back early (or with unowned work about)
does."""

from __future__ import annotations

from agent import policy
from agent.kb.facts import DroneFact, Facts, agreed_facts
from agent.kb.state import MissionState
from agent.messages import DroneStatus
from agent.policy import FleetSnapshot, PolicySettings, Trigger
from agent.sorties import DroneStart, SortieSettings, cut_sorties
from agent.vehicle import Telemetry
from auction.model import Assignment, AuctionId, Participant
from tests.agent.plans import coverage_mission, small_plan

PLAN = small_plan(rows=6, tables=3)
SPEC = coverage_mission(PLAN)
PASSES = [p.id for p in PLAN.passes]
HOME = PLAN.frame.to_lonlat([[-30.0, -20.0]])[0]
LAT, LON = float(HOME[1]), float(HOME[0])


def settings(swap_time_s: float = 60.0) -> PolicySettings:
    return PolicySettings(drone_id="1", endurance_s=300.0, swap_time_s=swap_time_s,
                          grace_s=5.0)


def state_with(*batches: Facts) -> MissionState:
    state = MissionState()
    state.merge(Facts(SPEC.mission_id, spec=SPEC, drones=(DroneFact("1", 0), DroneFact("2", 0))))
    for batch in batches:
        state.merge(batch)
    return state


def given(routes: dict[str, tuple[str, ...]]) -> Facts:
    assignment = Assignment(AuctionId(1, "1", 1), routes, (), tuple(routes), (), "d", 1, "t")
    return agreed_facts(SPEC.mission_id, assignment, set(SPEC.passes), "1", 1.0)


def telemetry(battery_pct: float) -> Telemetry:
    return Telemetry(connected=True, lat=LAT, lon=LON, home_lat=LAT, home_lon=LON,
                     home_abs_alt_m=50.0, battery_pct=battery_pct)


def status(drone: str, battery_pct: float) -> DroneStatus:
    return DroneStatus(drone_id=drone, incarnation=0, mission_id=SPEC.mission_id, state="x",
                       battery_pct=battery_pct, lat=LAT, lon=LON, rel_alt_m=0.0, in_air=False,
                       assigned=0, inspected=0, rejected=0, distance_m=0.0, digest="",
                       sent_at=0.0)


def test_with_swaps_a_participant_states_many_batteries_whatever_its_charge() -> None:
    state = state_with()
    terms = policy.participant_terms(state, settings())
    me = policy.participant_from_telemetry("1", telemetry(30.0), settings(), terms)
    assert me is not None
    assert (me.battery_pct, me.reserve_pct, me.endurance_s) == (100.0, 0.0,
                                                                policy.SORTIE_RANGE_S)
    without = policy.participant_from_telemetry(
        "1", telemetry(30.0), settings(0.0), policy.participant_terms(state, settings(0.0)))
    assert without is not None
    assert (without.battery_pct, without.endurance_s) == (30.0, 300.0)


def test_with_swaps_an_auction_offers_every_pass_to_drones_low_on_battery() -> None:
    state = state_with()
    me = policy.participant_from_telemetry("1", telemetry(30.0), settings(),
                                           policy.participant_terms(state, settings()))
    fleet = FleetSnapshot(me, frozenset({"2"}), reported={"2": status("2", 20.0)})
    plan = policy.plan_auction(state, fleet, settings())
    assert plan is not None
    assert {w.id for w in plan.waypoints} == set(PASSES)
    for p in plan.participants:
        assert p.battery_pct == 100.0
        assert p.endurance_s * p.speed_m_s > 10_000.0  # far beyond the whole plan
    # ... and a whole route is more than one battery: the executor flies it in sorties
    trips, _ = cut_sorties(state, PASSES, DroneStart("1", (LAT, LON), (LAT, LON)),
                           SortieSettings(endurance_s=300.0, altitude_m=SPEC.altitude_m))
    assert len(trips) >= 3


def test_back_from_a_planned_swap_no_auction_early_one_rebalances() -> None:
    state = state_with(given({"1": tuple(PASSES[:3]), "2": tuple(PASSES[3:])}))
    fleet = FleetSnapshot(Participant("1", LAT, LON), frozenset({"2"}),
                          reported={"2": status("2", 80.0)})
    planned = Trigger("back from a battery swap", 10.0, swapped="1")
    early = Trigger("back from a battery swap (came back early)", 10.0, swapped="1",
                    rebalance=True)
    assert not policy.still_needed(planned, state, fleet, settings(), ())
    assert policy.still_needed(early, state, fleet, settings(), ())
    decision = policy.decide(state, fleet, settings(), [early])
    assert decision.auction is not None
    assert {w.id for w in decision.auction.waypoints} == set(PASSES)
    agreed = [policy.AgreedAuction(11.0, Assignment(AuctionId(2, "1", 2), {}, (), ("1", "2"),
                                                    (), "d", 1, "t"))]
    assert not policy.still_needed(early, state, fleet, settings(), agreed)  # rebalanced


def test_back_from_a_swap_with_a_lost_drones_work_about_auctions_it() -> None:
    state = state_with(given({"1": tuple(PASSES[:3]), "2": tuple(PASSES[3:])}))
    fleet = FleetSnapshot(Participant("1", LAT, LON), frozenset(), lost_for_s={"2": 30.0})
    planned = Trigger("back from a battery swap", 10.0, swapped="1")
    assert policy.still_needed(planned, state, fleet, settings(), ())
