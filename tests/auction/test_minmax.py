"""Plugin `minmax` computed in one place (`auction.lockstep`): balance, energy, start
positions, committed work, speeds, and what it does with proposals it must not accept."""

from __future__ import annotations

import dataclasses
import itertools
import math
import random

import msgspec
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from auction.geo import LocalFrame
from auction.lockstep import run_lockstep
from auction.messages import MAX_WAYPOINTS, StartAuction
from auction.minmax import MinMaxAuction, decode_routes, encode_routes
from auction.model import AuctionId, Participant, Waypoint
from auction.plugin import Allocation, AuctionContext, BidChoice, ReceivedBid
from auction.registry import COSTS, DEFAULT_PLUGIN, PLUGINS, plugin_for_objective
from auction.spec import Spec, default_origin, prepare
from ground.pv_layout import pv_plant_layout
from swarmlink.config import DEFAULT_MAX_PAYLOAD
from swarmlink.messages import MessageRegistry
from tests.auction.instances import ORIGIN, offset, waypoints


def spec_of(wps: list[Waypoint], drones: list[Participant], plugin: str = "minmax") -> Spec:
    start = StartAuction(auction=AuctionId(1, "d1"), plugin=plugin,
                         origin=default_origin(wps, drones), waypoints=wps,
                         participants=drones)
    return prepare(start, "x", None, PLUGINS, COSTS)


def allocate(wps: list[Waypoint], drones: list[Participant],
             plugin: str = "minmax") -> tuple[Spec, dict[str, list[str]], list[str]]:
    spec = spec_of(wps, drones, plugin)
    alloc = run_lockstep(PLUGINS[plugin], spec).allocation
    ids = spec.waypoint_ids
    return (spec, {d: [ids[i] for i in r] for d, r in alloc.routes.items()},
            [ids[i] for i in alloc.unassigned])


def pv(m: int, seed: int) -> list[Waypoint]:
    return [p.to_auction(20.0) for p in pv_plant_layout(m, seed=seed)]


def at(lat_lon: tuple[float, float], n: int, **kw: float) -> list[Participant]:
    return [Participant(f"d{i + 1}", lat_lon[0], lat_lon[1], 0.0, **kw) for i in range(n)]


def lengths_m(spec: Spec, routes: dict[str, list[str]]) -> dict[str, float]:
    """Route lengths in float metres, from each drone's start (no return)."""
    out = {}
    for d, r in routes.items():
        pts = [np.asarray(spec.states[d].position)] + [spec.enu[spec.index[w]] for w in r]
        out[d] = float(sum(np.linalg.norm(b - a) for a, b in itertools.pairwise(pts)))
    return out


def exactly_once(routes: dict[str, list[str]], unassigned: list[str], wps: list[Waypoint]) -> None:
    flat = [w for r in routes.values() for w in r] + unassigned
    assert sorted(flat) == sorted(w.id for w in wps)


# ---- what the fleet gets ------------------------------------------------------------------

def test_it_is_the_default_and_the_makespan_objective() -> None:
    assert DEFAULT_PLUGIN == "minmax" == plugin_for_objective("makespan")
    assert plugin_for_objective("total-distance") == "sga"
    with pytest.raises(ValueError, match="unknown objective 'fastest'"):
        plugin_for_objective("fastest")


@pytest.mark.parametrize(("n", "m", "seed", "ratio"), [
    (6, 108, 0, 0.4),   # the case: the paper's rule gives one drone 101 waypoints
    (5, 30, 1, 0.8),
    (10, 200, 3, 0.8),
])
def test_from_a_common_launch_point_no_drone_idles_and_the_mission_is_shorter(
        n: int, m: int, seed: int, ratio: float) -> None:
    wps = pv(m, seed)
    launch = (min(w.lat for w in wps), min(w.lon for w in wps))
    spec, routes, unassigned = allocate(wps, at(launch, n))
    _, sga, _ = allocate(wps, at(launch, n), plugin="sga")
    exactly_once(routes, unassigned, wps)
    assert all(routes[d] for d in routes), "a drone is idle"
    assert any(not r for r in sga.values()), "the paper's rule idles drones here"
    assert max(lengths_m(spec, routes).values()) < ratio * max(lengths_m(spec, sga).values())


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(1, 8), st.integers(0, 60), st.integers(0, 2**32 - 1))
def test_from_a_common_launch_point_every_drone_works_when_there_is_enough_work(
        n: int, m: int, seed: int) -> None:
    rng = random.Random(seed)
    wps = waypoints(rng, m)
    _spec, routes, unassigned = allocate(wps, at(ORIGIN, n))
    exactly_once(routes, unassigned, wps)
    assert not unassigned
    if m >= n:
        assert all(routes.values()), "a drone is idle while another has more than its share"


def _range_m(p: Participant) -> float:
    return max(0.0, p.battery_pct - p.reserve_pct) / 100.0 * p.endurance_s * p.speed_m_s


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(1, 6), st.integers(0, 50), st.integers(0, 2**32 - 1))
def test_no_route_exceeds_its_drones_endurance_with_reserve(n: int, m: int, seed: int) -> None:
    rng = random.Random(seed)
    wps = waypoints(rng, m, size_m=900.0)
    drones = [Participant(f"d{i + 1}", *offset(rng.uniform(0, 900), rng.uniform(0, 900)), 0.0,
                          battery_pct=rng.uniform(20.0, 100.0), speed_m_s=rng.uniform(4.0, 12.0),
                          endurance_s=rng.uniform(60.0, 400.0), reserve_pct=25.0)
              for i in range(n)]
    spec, routes, unassigned = allocate(wps, drones)
    exactly_once(routes, unassigned, wps)
    by_id = {p.id: p for p in drones}
    for d, r in routes.items():
        if not r:
            continue
        home = np.asarray(spec.states[d].home)
        flown = lengths_m(spec, {d: r})[d] + float(np.linalg.norm(spec.enu[spec.index[r[-1]]]
                                                                  - home))
        assert flown <= _range_m(by_id[d]) + 0.01 * (len(r) + 2), (d, flown)
    for w in unassigned:  # left out only if no drone could still fit it in anywhere
        p = spec.enu[spec.index[w]]
        for d, r in routes.items():
            for i in range(len(r) + 1):
                longer = [*r[:i], w, *r[i:]]
                flown = lengths_m(spec, {d: longer})[d] + float(np.linalg.norm(
                    spec.enu[spec.index[longer[-1]]] - np.asarray(spec.states[d].home)))
                assert flown > _range_m(by_id[d]) - 0.01 * (len(longer) + 2), (w, d, i)
        del p


def test_a_waypoint_nobody_can_reach_and_return_from_is_left_unassigned() -> None:
    far = Waypoint("far", *offset(5000.0, 0.0), 20.0)
    near = [Waypoint(f"n{i}", *offset(10.0 * i, 10.0), 20.0) for i in range(5)]
    drones = at(ORIGIN, 2, endurance_s=600.0)  # (100-25)% of 600 s at 8 m/s: 3.6 km
    _, routes, unassigned = allocate([*near, far], drones)
    assert unassigned == ["far"]
    assert sorted(w for r in routes.values() for w in r) == sorted(w.id for w in near)


def test_drones_out_in_the_plant_take_the_work_around_them() -> None:
    centres = [(0.0, 0.0), (0.0, 400.0), (400.0, 0.0)]
    wps = [Waypoint(f"c{c}-{i}", *offset(n + 8.0 * (i % 4), e + 8.0 * (i // 4)), 20.0)
           for c, (n, e) in enumerate(centres) for i in range(12)]
    drones = [Participant(f"d{c + 1}", *offset(n, e), 0.0) for c, (n, e) in enumerate(centres)]
    _, routes, _ = allocate(wps, drones)
    for c in range(3):
        assert sorted(routes[f"d{c + 1}"]) == sorted(w.id for w in wps
                                                     if w.id.startswith(f"c{c}-"))


def test_a_drone_that_is_busy_longer_or_slower_takes_less() -> None:
    wps = pv(60, 4)
    launch = (min(w.lat for w in wps), min(w.lon for w in wps))
    even = at(launch, 2)
    _spec, base, _ = allocate(wps, even)
    busy = [msgspec.structs.replace(even[0], committed_m=300.0), even[1]]
    _, routes, _ = allocate(wps, busy)
    assert len(routes["d1"]) < len(base["d1"])
    slow = [msgspec.structs.replace(even[0], speed_m_s=4.0), even[1]]
    _, routes, _ = allocate(wps, slow)
    assert len(routes["d1"]) < len(routes["d2"])


def test_drones_agree_on_their_own_fresher_state() -> None:
    """A drone that moved since the StartAuction bids from where it is, and every member
    plans with that position (round 0 carries states)."""
    wps = pv(40, 2)
    spec = spec_of(wps, at((min(w.lat for w in wps), min(w.lon for w in wps)), 3))
    moved = dataclasses.replace(spec.states["d3"],
                                position=tuple(float(x) for x in spec.enu[-1]))
    fresh = run_lockstep(MinMaxAuction, spec, my_states={"d3": moved}).allocation
    stale = run_lockstep(MinMaxAuction, spec).allocation
    assert fresh != stale
    assert len(wps) - 1 in fresh.routes["d3"], "the waypoint it hovers over is its own"


# ---- what it does with bad or greedy proposals ----------------------------------------------

class _Rogue(MinMaxAuction):
    """A member whose every bid after round 0 is the given extra (round 0 honest)."""

    payload: bytes = b""

    def compute_bid(self, unclaimed: object, my_state: object) -> BidChoice:
        if self.round == 0:
            return super().compute_bid(unclaimed, my_state)  # type: ignore[arg-type]
        return BidChoice(None, None, self.payload)


def _run_with_rogue(spec: Spec, rogue: str, payload: bytes) -> dict[str, Allocation]:
    members = spec.participants
    plugins = {}
    for m in members:
        ctx = AuctionContext(spec.auction_id, m, members, spec.waypoint_ids, spec.enu,
                             dict(spec.states), spec.states[m], spec.cost)
        plugin = _Rogue(ctx) if m == rogue else MinMaxAuction(ctx)
        if isinstance(plugin, _Rogue):
            plugin.payload = payload
        plugins[m] = plugin
    rounds = 0
    while not plugins[members[0]].check_convergence():
        assert rounds <= plugins[members[0]].max_rounds()
        bids = [ReceivedBid(m, rounds, None, None, plugins[m].next_bid().extra)
                for m in members]
        for p in plugins.values():
            for b in bids:
                p.on_bid_received(b)
        rounds += 1
    return {m: p.allocation() for m, p in plugins.items()}


@pytest.mark.parametrize("payload", [
    b"\xff\x00garbage",
    encode_routes({0: np.arange(40, dtype=np.int64), 1: np.zeros(0, dtype=np.int64)}),
    encode_routes({1: np.array([0, 0, 1], dtype=np.int64)}),  # a waypoint twice
    encode_routes({1: np.array([10_000], dtype=np.int64)}),   # no such waypoint
    msgspec.msgpack.encode([[1], [2], b"\x01"]),              # odd byte count
])
def test_a_proposal_that_breaks_the_rules_changes_nothing(payload: bytes) -> None:
    wps = pv(40, 3)
    spec = spec_of(wps, at((min(w.lat for w in wps), min(w.lon for w in wps)), 4))
    silent = _run_with_rogue(spec, "d2", b"")["d1"]  # d2 proposes nothing at all
    got = _run_with_rogue(spec, "d2", payload)
    for alloc in got.values():
        assert alloc == silent
    ids = spec.waypoint_ids
    exactly_once({d: [ids[i] for i in r] for d, r in silent.routes.items()},
                 [ids[i] for i in silent.unassigned], wps)


# ---- wire sizes and exact arithmetic -------------------------------------------------------

def test_the_largest_start_and_opening_bid_fit_swarmlink_payloads() -> None:
    """MAX_WAYPOINTS passes with the longest ids and 20 drones: the StartAuction fits the
    default SwarmLink payload, and a round-0 bid carrying a whole candidate allocation fits a
    bid's `extra`."""
    wps = [msgspec.structs.replace(w, id=f"{i:0>64}", end=(w.lat + 1e-4, w.lon, w.alt_m))
           for i, w in enumerate(pv(MAX_WAYPOINTS, 1))]
    drones = at((min(w.lat for w in wps), min(w.lon for w in wps)), 20)
    start = StartAuction(auction=AuctionId(1, "d1"), origin=default_origin(wps, drones),
                         waypoints=wps, participants=drones)
    registry = MessageRegistry()
    registry.add(StartAuction)
    assert len(registry.encode(start)) < DEFAULT_MAX_PAYLOAD
    per = MAX_WAYPOINTS // 20
    routes = {k: np.arange(k * per, (k + 1) * per, dtype=np.int64) for k in range(20)}
    extra = encode_routes(routes)
    assert len(extra) < 16_384
    assert {k: list(v) for k, v in (decode_routes(extra, MAX_WAYPOINTS) or {}).items()} == {
        k: list(v) for k, v in routes.items()}


def test_distances_are_the_exactly_rounded_integer_root() -> None:
    from auction.exact import distances

    rng = np.random.default_rng(7)
    pts = rng.integers(-500_000, 500_000, size=(2000, 3), dtype=np.int64)
    got = distances(pts[:1000], pts[1000:])
    for (a, b), d in zip(zip(pts[:1000], pts[1000:], strict=True), got, strict=True):
        sq = int(((a - b) ** 2).sum())
        r = math.isqrt(sq)
        assert d == r + (sq - r * r > r)


def test_the_frame_is_metres_not_degrees() -> None:
    frame = LocalFrame(*ORIGIN)
    north = frame.point(*offset(100.0, 0.0), 0.0)
    assert abs(north[1] - 100.0) < 0.5
