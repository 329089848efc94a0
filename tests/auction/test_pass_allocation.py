"""Allocating passes (both plugins, computed in one place): every pass once or left out for
energy, routes within every battery counting passes and the way home from their far end, the
directions the executor is told are the ones the auction priced, serpentines over parallel
lines, and the orphaned re-auction of passes."""

from __future__ import annotations

import random

import msgspec
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from auction.exact import to_cm
from auction.lockstep import run_lockstep
from auction.messages import StartAuction
from auction.minmax_fleet import Drone, Fleet
from auction.model import AuctionId, Participant, Waypoint
from auction.passes import SECOND, pass_directions
from auction.registry import COSTS, PLUGINS
from auction.scope import plan_reauction
from auction.spec import Spec, default_origin, prepare
from tests.auction.instances import ORIGIN, offset, passes, tired
from tests.auction.passes_reference import Item, fly, rdist


def allocate(wps: list[Waypoint], drones: list[Participant], plugin: str = "minmax",
             cost: str = "euclidean") -> tuple[Spec, dict[str, list[int]], list[int]]:
    start = StartAuction(auction=AuctionId(1, "d1"), plugin=plugin, cost=cost,
                         origin=default_origin(wps, drones), waypoints=wps,
                         participants=drones)
    spec = prepare(start, "x", None, PLUGINS, COSTS)
    alloc = run_lockstep(PLUGINS[plugin], spec).allocation
    return spec, {d: list(r) for d, r in alloc.routes.items()}, list(alloc.unassigned)


def _items(spec: Spec) -> list[Item]:
    ends = to_cm(spec.ends)
    return [(tuple(int(v) for v in e[0]), tuple(int(v) for v in e[1]))  # type: ignore[misc]
            for e in ends]


def _drone(spec: Spec, d: str) -> Drone:
    return Drone.of(spec.states[d])


def _flown(spec: Spec, d: str, route: list[int]) -> tuple[int, int]:
    """(length, leg home) of `route` by the reference rule, in the auction's centimetres."""
    items = _items(spec)
    drone = _drone(spec, d)
    length, _, end = fly(drone.start, [items[i] for i in route])
    return length, rdist(end, drone.home)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(1, 6), st.integers(0, 45), st.integers(0, 2**32 - 1))
def test_minmax_gives_every_pass_once_within_every_battery_or_leaves_it_out(
        n: int, m: int, seed: int) -> None:
    rng = random.Random(seed)
    spec, routes, unassigned = allocate(passes(rng, m), tired(rng, n))
    assert sorted([i for r in routes.values() for i in r] + unassigned) == list(range(m))
    for d, r in routes.items():
        if r:
            length, home = _flown(spec, d, r)
            assert length + home <= _drone(spec, d).range_cm, d
    for w in unassigned:  # left out only if it fits nowhere, by the rule
        for d, r in routes.items():
            for i in range(len(r) + 1):
                length, home = _flown(spec, d, [*r[:i], w, *r[i:]])
                assert length + home > _drone(spec, d).range_cm, (w, d, i)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(1, 6), st.integers(0, 45), st.integers(0, 2**32 - 1))
def test_the_papers_rule_gives_every_pass_once_and_declines_what_it_cannot_fly_home_from(
        n: int, m: int, seed: int) -> None:
    rng = random.Random(seed)
    drones = tired(rng, n)
    spec, routes, unassigned = allocate(passes(rng, m), drones, "sga", "energy")
    assert sorted([i for r in routes.values() for i in r] + unassigned) == list(range(m))
    slack = 0.05  # metres: the rule decides in centimetres, the energy check in metres
    for d, r in routes.items():
        length, home = _flown(spec, d, r)
        range_m = spec.states[d].range_m
        assert (length + home) / 100 <= range_m + slack * (len(r) + 1), d
        for w in unassigned:  # nobody could append it and still get home
            longer, back = _flown(spec, d, [*r, w])
            assert (longer + back) / 100 > range_m - slack * (len(r) + 2), (w, d)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(1, 6), st.integers(1, 45), st.integers(0, 2**32 - 1), st.booleans())
def test_the_executor_is_told_the_directions_the_auction_priced(
        n: int, m: int, seed: int, spread: bool) -> None:
    rng = random.Random(seed)
    wps = passes(rng, m)
    drones = tired(rng, n) if spread else [Participant(f"d{i + 1}", *ORIGIN, 0.0)
                                             for i in range(n)]
    spec, routes, _ = allocate(wps, drones)
    fleet = Fleet.of(to_cm(spec.ends), [_drone(spec, d) for d in spec.participants])
    by_id = {p.id: p for p in drones}
    for k, d in enumerate(spec.participants):
        r = routes[d]
        walk = fleet.walk(k, np.array(r, dtype=np.int64))
        p = by_id[d]
        told = pass_directions((p.lat, p.lon, p.alt_m), [wps[i] for i in r],
                               origin=spec.start.origin)
        assert told == [bool(e == SECOND) for e in walk.entries]
        assert walk.length == _flown(spec, d, r)[0]


def _lines(count: int, spacing_m: float, length_m: float, east_m: float = 0.0) -> list[Waypoint]:
    out = []
    for i in range(count):
        a, b = offset(spacing_m * i, east_m), offset(spacing_m * i, east_m + length_m)
        out.append(Waypoint(f"l{i:02d}", a[0], a[1], 20.0, end=(b[0], b[1], 20.0)))
    return out


def _lengths_m(spec: Spec, routes: dict[str, list[int]]) -> dict[str, float]:
    return {d: _flown(spec, d, r)[0] / 100 for d, r in routes.items()}


def test_one_drone_flies_parallel_lines_as_a_serpentine() -> None:
    wps = _lines(8, 10.0, 100.0)
    shuffled = random.Random(3).sample(wps, len(wps))
    spec, routes, _ = allocate(shuffled, [Participant("d1", *offset(-10.0, 0.0), 0.0)])
    flown = [shuffled[i].id for i in routes["d1"]]
    assert flown == [w.id for w in wps]
    assert pass_directions((*offset(-10.0, 0.0), 0.0), [shuffled[i] for i in routes["d1"]]) == [
        False, True] * 4
    assert _lengths_m(spec, routes)["d1"] == pytest.approx(np.hypot(10, 20) + 800 + 70, rel=1e-3)


@pytest.mark.parametrize("n", [2, 4])
def test_drones_from_one_launch_point_share_parallel_lines_evenly(n: int) -> None:
    wps = _lines(24, 8.0, 120.0, east_m=20.0)
    drones = [Participant(f"d{i + 1}", *ORIGIN, 0.0) for i in range(n)]
    spec, routes, _ = allocate(wps, drones)
    _, sga, _ = allocate(wps, drones, "sga")
    spans = _lengths_m(spec, routes)
    one = _lengths_m(*allocate(wps, drones[:1])[:2])["d1"]
    assert all(routes.values()), "a drone is idle"
    assert max(spans.values()) < 1.25 * one / n
    assert max(spans.values()) < max(_lengths_m(spec, sga).values())


def test_a_pass_whose_far_end_no_battery_gets_home_from_is_left_out() -> None:
    near = _lines(4, 10.0, 50.0)
    far_a, far_b = offset(0.0, 100.0), offset(0.0, 3000.0)
    far = Waypoint("far", far_a[0], far_a[1], 20.0, end=(far_b[0], far_b[1], 20.0))
    drones = [Participant(f"d{i + 1}", *ORIGIN, 0.0, endurance_s=600.0) for i in range(2)]
    spec, routes, unassigned = allocate([*near, far], drones)  # 3.6 km of range each
    assert [spec.waypoint_ids[i] for i in unassigned] == ["far"]
    assert sorted(i for r in routes.values() for i in r) == [0, 1, 2, 3]


def test_the_orphaned_reauction_bids_from_the_far_end_of_each_kept_pass() -> None:
    east = _lines(1, 0.0, 100.0, east_m=10.0)[0]             # flown west to east
    back = Waypoint("back", *offset(50.0, 110.0), 20.0, end=(*offset(50.0, 10.0), 20.0))
    lost = Waypoint("orphan", *offset(100.0, 0.0), 20.0)
    d1 = Participant("d1", *ORIGIN, 20.0, endurance_s=1000.0, speed_m_s=10.0)
    plan = plan_reauction("orphaned", [east, back, lost], {"d1": [east.id, back.id],
                                                           "d2": [lost.id]}, [d1], lost=["d2"])
    moved = plan.participants[0]
    assert [w.id for w in plan.waypoints] == ["orphan"]
    assert (moved.lat, moved.lon) == pytest.approx(offset(50.0, 10.0), abs=1e-7)
    flown = 10.0 + 100.0 + 50.0 + 100.0   # to the pass, along it, over to the next, along it
    assert moved.committed_m == pytest.approx(flown, abs=0.1)
    assert moved.battery_pct == pytest.approx(100.0 - 100.0 * flown / 10_000.0, abs=0.01)
    assert msgspec.structs.replace(moved, lat=d1.lat, lon=d1.lon).home_position == (
        d1.lat, d1.lon, d1.alt_m)
