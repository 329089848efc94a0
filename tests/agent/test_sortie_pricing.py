"""The auction prices sorties (`auction.sortie_clock`): with battery swaps a route costs the
time its sorties take, as the forecast and the executor cut and fly it (`agent.sorties`);
without swaps nothing changes; every member prices alike."""

from __future__ import annotations

import random
from dataclasses import replace

import numpy as np
import pytest

from agent.config import FlightConfig
from agent.kb.state import MissionState
from agent.sorties import DroneStart, SortieSettings, auction_terms, forecast
from agent.work import work_items, work_speed_m_s
from auction.exact import to_cm
from auction.lockstep import run_lockstep
from auction.messages import StartAuction
from auction.minmax import MinMaxAuction
from auction.minmax_fleet import Drone, Fleet
from auction.minmax_sorties import relieve_swaps
from auction.model import AuctionId, Participant
from auction.plugin import CostRegistry, PluginRegistry
from auction.registry import COSTS, PLUGINS
from auction.sortie_clock import TICKS_PER_S, SortieClock, SortieTerms
from auction.spec import Spec, default_origin, prepare
from tests.agent.test_sorties import PASSES, PLAN, SITE, settings, state

AGREE = 0.005
"""How far (a share) the auction's price of a route may be from the forecast's time for it:
the executor leaves a pass at its run-out, a few metres short of the end the auction flies
the next leg from."""


FAR_LONLAT = PLAN.frame.to_lonlat([[170.0, -20.0]])[0]
FAR = (float(FAR_LONLAT[1]), float(FAR_LONLAT[0]))
"""A second launch site, 200 m east of the first."""


def start_auction(drones: int, sorties: SortieTerms | None,
                  order: list[int] | None = None,
                  sites: dict[str, tuple[float, float]] | None = None) -> StartAuction:
    """`drones` drones on the ground at SITE (or each at its `sites` entry)."""
    s = state()
    items = work_items(s, PASSES)
    speed = work_speed_m_s(s, PASSES, 8.0)
    at = sites or {}
    fleet = [Participant(str(i + 1), *at.get(str(i + 1), SITE), 0.0, 100.0, speed, 1e6, 0.0)
             for i in (order or range(drones))]
    return StartAuction(auction=AuctionId(1, "1"), origin=default_origin(items, fleet),
                        waypoints=items, participants=fleet, sorties=sorties)


def spec_of(start: StartAuction) -> Spec:
    plugins: PluginRegistry = PLUGINS
    costs: CostRegistry = COSTS
    return prepare(start, "1", None, plugins, costs)


def allocate(start: StartAuction) -> dict[str, list[str]]:
    spec = spec_of(start)
    got = run_lockstep(MinMaxAuction, spec).allocation
    return {d: [spec.waypoint_ids[i] for i in r] for d, r in got.routes.items()}


def auction_price_s(start: StartAuction, drone: str, route: list[str]) -> float:
    """The auction's time for `drone` flying `route` (seconds)."""
    spec = spec_of(start)
    assert spec.start.sorties is not None
    state_ = spec.states[drone]
    fleet = Fleet.of(to_cm(spec.ends), [Drone.of(state_)],
                     [SortieClock(spec.start.sorties, state_.speed_m_s)])
    return fleet.route_ticks(0, [spec.index[w] for w in route]) / TICKS_PER_S


def forecast_s(routes: dict[str, list[str]], s: SortieSettings) -> float:
    starts = [DroneStart(d, SITE, SITE) for d in sorted(routes)]
    return forecast(state(), routes, starts, s).mission_time_s


@pytest.mark.parametrize("order", ["as planned", "reversed", "shuffled"])
def test_the_auction_prices_a_route_as_the_forecast_cuts_and_flies_it(order: str) -> None:
    route = list(PASSES)
    if order == "reversed":
        route.reverse()
    elif order == "shuffled":
        random.Random(7).shuffle(route)
    s = settings(crews=1)
    start = start_auction(1, s.auction_terms())
    flown = forecast(state(), {"1": route}, [DroneStart("1", SITE, SITE)], s)
    assert len(flown.sorties["1"]) >= 3  # swaps, returns and take-offs are in the price
    assert auction_price_s(start, "1", route) == pytest.approx(flown.mission_time_s,
                                                               rel=AGREE)


def test_the_auction_queues_the_swaps_for_the_crews_as_the_forecast_does() -> None:
    s = settings(crews=1)
    start = start_auction(3, s.auction_terms())
    routes = {"1": PASSES[:2], "2": PASSES[2:4], "3": PASSES[4:]}
    spec = spec_of(start)
    members = list(spec.participants)
    fleet = Fleet.of(to_cm(spec.ends), [Drone.of(spec.states[m]) for m in members],
                     [SortieClock(s.auction_terms(), spec.states[m].speed_m_s) for m in members])
    indices = [np.array([spec.index[w] for w in routes[m]]) for m in members]
    queued = fleet.span(indices, np.zeros(3, dtype=np.int64)) / TICKS_PER_S
    alone = max(fleet.route_ticks(k, r) for k, r in enumerate(indices)) / TICKS_PER_S
    flown = forecast(state(), routes, [DroneStart(m, SITE, SITE) for m in members], s)
    assert flown.swaps and queued > alone  # one crew: drones wait for it
    assert queued == pytest.approx(flown.mission_time_s, rel=AGREE)


def fleet_of(start: StartAuction, s: SortieSettings) -> tuple[Fleet, list[str]]:
    spec = spec_of(start)
    members = list(spec.participants)
    return Fleet.of(to_cm(spec.ends), [Drone.of(spec.states[m]) for m in members],
                    [SortieClock(s.auction_terms(), spec.states[m].speed_m_s)
                     for m in members]), members


def test_a_drone_is_priced_out_from_and_back_to_its_own_launch_site() -> None:
    s = settings(crews=1)
    route = PASSES[:3]
    start = start_auction(2, s.auction_terms(), sites={"2": FAR})
    flown = forecast(state(), {"1": route, "2": route},
                     [DroneStart("1", SITE, SITE, crews_at="west"),
                      DroneStart("2", FAR, FAR, crews_at="east")], s)
    near, far = (auction_price_s(start, d, route) for d in ("1", "2"))
    assert far > near  # the legs out from and back to the site 200 m away
    assert len(flown.sorties["2"]) >= 2  # a return to its site between sorties too
    for drone, priced in (("1", near), ("2", far)):
        assert priced == pytest.approx(flown.sorties[drone][-1].landed_at, rel=AGREE)


def test_each_launch_site_s_crews_swap_its_own_drones_as_the_forecast_and_the_sim_queue_them(
) -> None:
    s = settings(crews=1)
    routes = {"1": PASSES[:3], "2": PASSES[3:], "3": PASSES[::-1][:3]}
    apart = {"2": FAR}
    shared, members = fleet_of(start_auction(3, s.auction_terms()), s)
    own, _ = fleet_of(start_auction(3, s.auction_terms(), sites=apart), s)
    assert shared.sites == [0, 0, 0] and own.sites == [0, 1, 0]
    spec = spec_of(start_auction(3, s.auction_terms()))
    indices = [np.array([spec.index[w] for w in routes[m]]) for m in members]
    none = np.zeros(3, dtype=np.int64)
    starts = [DroneStart(m, apart.get(m, SITE), apart.get(m, SITE),
                         crews_at="east" if m in apart else "west") for m in members]
    flown = forecast(state(), routes, starts, s)
    assert len({w.drone_id for w in flown.swaps}) == 3
    assert all(w.starts_at == w.landed_at for w in flown.swaps if w.drone_id == "2")
    assert any(w.starts_at > w.landed_at for w in flown.swaps)  # 1 and 3 share a crew
    assert own.span(indices, none) / TICKS_PER_S == pytest.approx(flown.mission_time_s,
                                                                  rel=AGREE)
    together = forecast(state(), routes, [replace(d, crews_at="") for d in starts], s)
    assert together.mission_time_s > flown.mission_time_s  # one crew for all three: longer
    assert own.with_drones(shared.drones).span(indices, none) > own.span(indices, none)


def test_a_drone_gives_its_last_sorties_away_where_the_crews_queue_would_hold_the_fleet(
) -> None:
    s = settings(crews=1)
    spec = spec_of(start_auction(3, s.auction_terms()))
    members = list(spec.participants)
    drones = [Drone.of(spec.states[m]) for m in members]
    clocks = [SortieClock(s.auction_terms(), spec.states[m].speed_m_s) for m in members]
    fleet = Fleet.of(to_cm(spec.ends), drones, clocks)
    one = np.array([spec.index[w] for w in PASSES])
    routes = [one, one[:0], one[:0]]
    none = np.zeros(3, dtype=np.int64)
    got = relieve_swaps(fleet, routes)
    assert sorted(int(w) for r in got for w in r) == sorted(int(w) for w in one)
    assert len(fleet.sorties(0, got[0])) < len(fleet.sorties(0, one))
    assert fleet.span(got, none) < fleet.span(routes, none)
    flat = Fleet.of(to_cm(spec.ends), drones)
    assert relieve_swaps(flat, routes) is routes


def test_two_drones_priced_by_their_sorties_finish_strictly_sooner_than_by_length() -> None:
    s = settings(endurance_s=225.0)  # the work is two batteries' short: by length one
    flat = allocate(start_auction(2, None))  # route takes a second sortie
    priced = allocate(start_auction(2, s.auction_terms()))
    assert sorted(w for r in priced.values() for w in r) == sorted(PASSES)
    assert max(len(forecast(state(), priced, [DroneStart(d, SITE, SITE)], s).sorties[d])
               for d in priced) == 1
    assert forecast_s(priced, s) < forecast_s(flat, s) - 60.0


def test_without_swaps_the_auction_prices_by_length_as_before() -> None:
    assert auction_terms(FlightConfig(swap_time_s=0.0), state()) is None
    assert auction_terms(FlightConfig(swap_time_s=60.0), MissionState()) is None
    terms = auction_terms(FlightConfig(swap_time_s=60.0, endurance_s=300.0), state())
    assert terms is not None and terms.swap_time_s == 60.0
    plain = start_auction(2, None)
    assert "sorties" not in plain.spec_hash()  # hashes as before sorties existed
    assert allocate(plain) == allocate(start_auction(2, auction_terms(FlightConfig(), state())))
    assert allocate(plain) != allocate(start_auction(2, terms))


def test_every_member_prices_and_allocates_alike() -> None:
    terms = settings().auction_terms()
    first = allocate(start_auction(3, terms))
    assert allocate(start_auction(3, terms, order=[2, 0, 1])) == first
    spec = spec_of(start_auction(3, terms))
    members = [spec_of(start_auction(3, terms)) for _ in range(2)]
    route = [spec.index[w] for w in first["1"]]
    prices = {Fleet.of(to_cm(m.ends), [Drone.of(m.states["1"])],
                       [SortieClock(terms, m.states["1"].speed_m_s)]).route_ticks(0, route)
              for m in (spec, *members)}
    assert len(prices) == 1


def test_bad_sortie_terms_from_a_peer_are_refused() -> None:
    bad = SortieTerms(300.0, 25.0, 60.0, 8.0, 1.0, 20.0, 3.0,
                      model=settings().model.__class__(accel_m_s2=0.0))
    with pytest.raises(ValueError, match="flight model"):
        start_auction(2, bad).check()
    assert np.isfinite(auction_price_s(start_auction(1, settings().auction_terms()), "1",
                                       PASSES[:2]))
