"""Sorties (`agent.sorties`): a route is cut where the next item and the return no longer fit
the battery above the reserve, every sortie lands with the reserve, an item longer than a
battery is reported, the crews serve drones in the order they land, and the mission time is
the last landing."""

from __future__ import annotations

import itertools
from dataclasses import replace

import numpy as np
import pytest

from agent.kb.facts import Facts
from agent.kb.state import MissionState
from agent.sorties import (
    DroneStart,
    FlightModel,
    SortieSettings,
    Work,
    cut_sorties,
    fits,
    forecast,
)
from tests.agent.plans import coverage_mission, small_plan

PLAN = small_plan(rows=6, tables=3)
SPEC = coverage_mission(PLAN)
PASSES = [p.id for p in PLAN.passes]
SITE_LONLAT = PLAN.frame.to_lonlat([[-30.0, -20.0]])[0]
SITE = (float(SITE_LONLAT[1]), float(SITE_LONLAT[0]))


def state() -> MissionState:
    s = MissionState()
    s.merge(Facts(SPEC.mission_id, spec=SPEC))
    return s


def settings(**changes: float) -> SortieSettings:
    base = {"endurance_s": 300.0, "reserve_pct": 25.0, "altitude_m": SPEC.altitude_m,
            "swap_time_s": 60.0, "crews": 1}
    base.update(changes)
    return SortieSettings(**base)  # type: ignore[arg-type]


def from_site(item: str) -> float:
    """Seconds to fly `item` from the site."""
    work = Work(state(), PASSES, SITE)
    return work.fly(work.enu(SITE), item, settings()).seconds


def at_site(drone: str = "1", battery: float = 100.0) -> DroneStart:
    return DroneStart(drone, SITE, SITE, battery)


def test_the_plan_needs_several_batteries_for_this_test() -> None:
    work = sum(from_site(p) for p in PASSES)
    assert work > 1.5 * 300.0 * 0.75


def test_a_route_is_cut_where_the_next_item_no_longer_fits_and_every_sortie_keeps_the_reserve(
) -> None:
    trips, unflyable = cut_sorties(state(), PASSES, at_site(), settings())
    assert not unflyable
    assert len(trips) >= 3
    assert [w for t in trips for w in t.items] == PASSES  # in route order, each once
    for trip in trips:
        assert trip.landing_pct >= 25.0
    for trip, after in itertools.pairwise(trips):
        # from the site with a fresh battery, the next sortie's first item would not have fit
        again, _ = cut_sorties(state(), [*trip.items, after.items[0]], at_site(), settings())
        assert [t.items for t in again] == [trip.items, after.items[:1]]


def test_a_bigger_battery_flies_fewer_sorties() -> None:
    short, _ = cut_sorties(state(), PASSES, at_site(), settings(endurance_s=300.0))
    long, _ = cut_sorties(state(), PASSES, at_site(), settings(endurance_s=900.0))
    assert len(long) < len(short)


def test_an_item_longer_than_a_full_battery_is_reported_not_flown() -> None:
    trips, unflyable = cut_sorties(state(), PASSES, at_site(), settings(endurance_s=60.0))
    assert unflyable == PASSES
    assert trips == []


def test_the_fit_check_is_the_flight_model() -> None:
    s, item = state(), PASSES[0]
    work = Work(s, [item], SITE)
    leg = work.fly(work.enu(SITE), item, settings())
    back = float(np.linalg.norm(leg.end - work.enu(SITE)))
    need = leg.seconds + FlightModel().return_s(back, SPEC.altitude_m)
    just = 25.0 + 100.0 * need / 300.0
    assert fits(s, SITE, item, site=SITE, battery_pct=just + 0.5, settings=settings())
    assert not fits(s, SITE, item, site=SITE, battery_pct=just - 3.0, settings=settings())


def test_a_drone_landed_with_a_spent_battery_queues_for_a_swap_first() -> None:
    fresh = forecast(state(), {"1": PASSES[:1]}, [at_site()], settings())
    spent = forecast(state(), {"1": PASSES[:1]}, [at_site(battery=40.0)], settings())
    assert not fresh.swaps
    assert spent.swaps[0].starts_at == 0.0
    assert spent.mission_time_s == pytest.approx(
        fresh.mission_time_s + 60.0 + FlightModel().rejoin_s)


def test_one_crew_serves_drones_in_landing_order_and_they_wait() -> None:
    routes = {"1": PASSES, "2": PASSES[::-1]}
    starts = [at_site("1"), at_site("2")]
    one = forecast(state(), routes, starts, settings(crews=1))
    two = forecast(state(), routes, starts, settings(crews=2))
    landings = sorted(one.swaps, key=lambda s: s.landed_at)
    assert [s.starts_at for s in landings] == sorted(s.starts_at for s in landings)
    for swap in one.swaps:
        assert swap.done_at == pytest.approx(swap.starts_at + 60.0)
        assert swap.starts_at >= swap.landed_at
    busy = sorted(one.swaps, key=lambda s: s.starts_at)
    for a, b in itertools.pairwise(busy):
        assert b.starts_at >= a.done_at  # one person: one swap at a time
    assert any(s.starts_at > s.landed_at for s in one.swaps)  # someone queued
    assert two.mission_time_s < one.mission_time_s
    assert all(s.starts_at == s.landed_at for s in two.swaps)  # two people: nobody waits


def test_each_launch_site_has_its_own_crews() -> None:
    routes = {"1": PASSES, "2": PASSES[::-1]}
    shared = forecast(state(), routes, [at_site("1"), at_site("2")], settings(crews=1))
    own = forecast(state(), routes, [replace(at_site("1"), crews_at="west"),
                                     replace(at_site("2"), crews_at="east")], settings(crews=1))
    assert any(s.starts_at > s.landed_at for s in shared.swaps)
    assert own.swaps and all(s.starts_at == s.landed_at for s in own.swaps)
    assert own.mission_time_s < shared.mission_time_s


def test_a_drone_takes_off_from_and_lands_at_its_own_site() -> None:
    far_lonlat = PLAN.frame.to_lonlat([[170.0, -20.0]])[0]
    far = (float(far_lonlat[1]), float(far_lonlat[0]))
    near, _ = cut_sorties(state(), PASSES[:1], at_site(), settings())
    # a site 200 m east: the same item costs the legs out from it and back to it
    away, _ = cut_sorties(state(), PASSES[:1], DroneStart("1", far, far), settings())
    assert away[0].seconds > near[0].seconds and away[0].landing_pct < near[0].landing_pct


def test_the_mission_time_is_the_last_landing_and_counts_the_ground_time() -> None:
    got = forecast(state(), {"1": PASSES}, [at_site()], settings())
    trips = got.sorties["1"]
    assert got.mission_time_s == trips[-1].landed_at
    assert got.ground_time_s("1") == pytest.approx(
        (len(trips) - 1) * (60.0 + FlightModel().rejoin_s))
    assert got.next_swap("1") == got.swaps[0]
    flight = sum(t.landed_at - t.takeoff_at for t in trips)
    assert got.mission_time_s == pytest.approx(flight + got.ground_time_s("1"))


def test_a_drone_in_the_air_finishes_its_sortie_first() -> None:
    s = state()
    mid = DroneStart("1", SITE, SITE, 60.0, in_air=True)
    trips, _ = cut_sorties(s, PASSES, mid, settings())
    fresh, _ = cut_sorties(s, PASSES, at_site(), settings())
    assert not trips[0].from_ground
    assert len(trips[0].items) < len(fresh[0].items)


def test_the_landing_profile_follows_px4s_speeds() -> None:
    model = FlightModel()
    assert model.landing_s(5.0) == pytest.approx(5.0 / 0.7 + 2.0)
    assert model.landing_s(30.0) > 20.0 / 1.5 + 5.0 / 1.5 + 5.0 / 0.7 + 2.0
    assert model.landing_s(30.0) < 20.0 / 1.5 + 5.0 / 0.7 + 5.0 / 0.7 + 2.0
    assert model.leg_s(100.0, 8.0) == pytest.approx(100.0 / 8.0 + 8.0 / 3.0)
    assert model.return_s(0.0, 32.5) < model.return_s(100.0, 32.5)
