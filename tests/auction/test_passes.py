"""Pass geometry: the direction rule, walks and cascades, route pricing, the search graph, the
directions the executor is told, and what passes look like on the wire."""

from __future__ import annotations

import hashlib

import msgspec
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from auction.costs import DroneState, EnergyAwareCost, EuclideanCost
from auction.exact import Ints
from auction.geo import LocalFrame
from auction.messages import StartAuction
from auction.minmax_fleet import Drone, Fleet
from auction.model import AuctionId, Participant, Waypoint
from auction.passes import (
    Cascade,
    entry_ends,
    pass_directions,
    route_length_m,
    route_walk,
    sequence_legs,
)
from auction.registry import DEFAULT_PLUGIN
from tests.auction.instances import ORIGIN, offset
from tests.auction.passes_reference import fly, rdist

# Coordinates on a coarse grid of a few metres: ends often tie, passes often share ends.
coord = st.integers(-3, 3).map(lambda v: v * 250)
point = st.tuples(coord, coord, st.just(0))
item = st.one_of(point.map(lambda p: (p, p)), st.tuples(point, point))
sequence = st.lists(item, max_size=14)


def _ends(items: list[tuple[tuple[int, int, int], tuple[int, int, int]]]) -> Ints:
    return np.array(items, dtype=np.int64).reshape(-1, 2, 3)


def test_the_rule_enters_by_the_nearer_end_and_a_tie_goes_to_the_first() -> None:
    assert list(entry_ends(np.array([5, 5, 7]), np.array([6, 5, 3]))) == [0, 0, 1]


@settings(max_examples=300, deadline=None)
@given(point, sequence)
def test_a_walk_flies_every_item_by_the_rule(start: tuple[int, int, int],
                                              items: list) -> None:  # type: ignore[type-arg]
    got = route_walk(np.array(start), _ends(items))
    length, entries, _ = fly(start, items)
    assert got.length == length
    assert list(got.entries) == entries


@settings(max_examples=300, deadline=None)
@given(st.lists(item, min_size=1, max_size=14), st.data())
def test_a_cascade_prices_any_stretch_entered_from_either_end(items: list,  # type: ignore[type-arg]
                                                              data: st.DataObject) -> None:
    ends = _ends(items)
    own = np.array([rdist(a, b) for a, b in items], dtype=np.int64)
    c = Cascade(sequence_legs(ends), own)
    a = data.draw(st.integers(0, len(items) - 1))
    b = data.draw(st.integers(a, len(items) - 1))
    left_by = data.draw(st.integers(0, 1))
    cost, end = c.stretch(a, left_by, b)
    length, entries, _ = fly(items[a][left_by], items[a + 1:b + 1])
    assert int(cost) == length
    expected = (1 - entries[-1]) if entries else left_by
    assert int(end) == expected


def _fleet(items: list, start: tuple[int, int, int]) -> Fleet:  # type: ignore[type-arg]
    drone = Drone(start, (0, 0, 0), 10**9, 8000)
    return Fleet.of(_ends(items), [drone])


@settings(max_examples=200, deadline=None)
@given(point, st.lists(item, min_size=1, max_size=12), st.data())
def test_a_route_view_prices_an_insertion_or_a_removal_exactly(
        start: tuple[int, int, int], items: list, data: st.DataObject) -> None:  # type: ignore[type-arg]
    fleet = _fleet(items, start)
    size = data.draw(st.integers(0, len(items) - 1))
    route = np.arange(size, dtype=np.int64)
    view = fleet.view(0, route)
    w = len(items) - 1
    at = np.arange(size + 1)
    length, home = view.insertions(at, np.full(size + 1, w))
    floor = view.insertion_floor()
    for i in range(size + 1):
        new = [items[j] for j in np.insert(route, i, w)]
        ref, _, end = fly(start, new)
        assert (int(length[i]), int(home[i])) == (ref, rdist(end, (0, 0, 0)))
        first_leg = min(rdist(start, e) for e in items[w]) if i == 0 else 0
        back = min(rdist(e, (0, 0, 0)) for e in items[w]) if i == size else 0
        assert floor[i] + rdist(*items[w]) + first_leg + back <= ref + rdist(end, (0, 0, 0))
    if size >= 2:
        length, home = view.removals()
        for i in range(size):
            ref, _, end = fly(start, [items[j] for j in np.delete(route, i)])
            assert (int(length[i]), int(home[i])) == (ref, rdist(end, (0, 0, 0)))


@settings(max_examples=200, deadline=None)
@given(point, sequence)
def test_the_search_graph_flies_a_path_by_the_rule(start: tuple[int, int, int],
                                                   items: list) -> None:  # type: ignore[type-arg]
    fleet = _fleet(items, start)
    graph, first = fleet.graph(np.array([start, (0, 0, 0)]), np.arange(len(items)))
    st_ = graph.state(np.concatenate([[0], first]).astype(np.int64))
    length, entries, _ = fly(start, items)
    assert st_.length == length == fleet.cost(0, np.arange(len(items))).length
    for p, e in enumerate(entries):
        node = int(first[p]) if e == 0 else int(graph.other[first[p]])
        assert st_.ins[p + 1] == node


def _line(name: str, north: float, east: float, length: float, alt: float = 20.0) -> Waypoint:
    a, b = offset(north, east), offset(north, east + length)
    return Waypoint(name, a[0], a[1], alt, end=(b[0], b[1], alt))


def test_parallel_lines_are_flown_as_a_serpentine() -> None:
    lines = [_line(f"l{i}", 10.0 * i, 0.0, 100.0) for i in range(4)]
    start = (*offset(-5.0, -5.0), 20.0)
    assert pass_directions(start, lines) == [False, True, False, True]
    frame = LocalFrame(*ORIGIN, 0.0)
    flown = route_length_m(frame, start, lines)
    assert flown == pytest.approx(np.hypot(5, 5) + 4 * 100 + 3 * 10, abs=0.2)


def test_a_drone_as_near_to_both_ends_enters_by_the_first() -> None:
    line = _line("l", 0.0, -50.0, 100.0)
    assert pass_directions((*offset(30.0, 0.0), 20.0), [line]) == [False]
    assert pass_directions((*offset(0.0, 60.0), 20.0), [line]) == [True]


def test_a_point_is_a_pass_of_length_zero() -> None:
    p = Waypoint("p", *offset(10.0, 0.0), 20.0)
    assert p.end_position == (p.lat, p.lon, p.alt_m)
    assert pass_directions((*ORIGIN, 20.0), [p]) == [False]
    assert route_length_m(LocalFrame(*ORIGIN, 0.0), (*ORIGIN, 20.0), [p]) == pytest.approx(10.0,
                                                                                        abs=0.05)


# ---- costs for the paper's rule -------------------------------------------------------------

def _state(**kw: float) -> DroneState:
    return DroneState("d1", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), **kw)


def test_taking_a_pass_costs_the_leg_to_its_nearer_end_and_the_pass() -> None:
    ends = np.array([[[100.0, 0.0, 0.0], [10.0, 0.0, 0.0]],   # enter at x=10, fly to 100
                     [[0.0, 20.0, 0.0], [0.0, 20.0, 0.0]]])  # a point 20 m away
    assert EuclideanCost().costs(_state(), ends) == pytest.approx([100.0, 20.0])
    after = _state().taking(ends[0])
    assert after.position == (100.0, 0.0, 0.0) and after.travelled_m == pytest.approx(100.0)


def test_a_pass_whose_far_end_leaves_too_little_for_the_way_home_is_not_taken() -> None:
    # 400 m of range: reaching the pass (10 m), flying it (200 m) and back (210 m) is 420 m
    tight = _state(battery_pct=60.0, reserve_pct=20.0, endurance_s=100.0, speed_m_s=10.0)
    far = np.array([[[10.0, 0.0, 0.0], [210.0, 0.0, 0.0]]])
    near = np.array([[[10.0, 0.0, 0.0], [150.0, 0.0, 0.0]]])
    assert np.isinf(EnergyAwareCost().costs(tight, far)).all()
    assert EnergyAwareCost().costs(tight, near) == pytest.approx([150.0])


# ---- the wire -------------------------------------------------------------------------------

class _OldWaypoint(msgspec.Struct, frozen=True, array_like=True):
    """The work unit as drones that predate passes decode it."""

    id: str
    lat: float
    lon: float
    alt_m: float = 0.0


class _OldStart(msgspec.Struct, frozen=True, kw_only=True):
    auction: AuctionId
    attempt: int = 0
    reason: str = ""
    plugin: str = "sga"
    cost: str = "euclidean"
    origin: tuple[float, float, float]
    waypoints: list[_OldWaypoint]
    participants: list[Participant]


def _old_hash(wire: bytes) -> str:
    old = msgspec.msgpack.decode(wire, type=_OldStart)
    return hashlib.sha256(msgspec.msgpack.encode(old)).hexdigest()[:16]


def _start(wps: list[Waypoint]) -> StartAuction:
    return StartAuction(auction=AuctionId(1, "d1", 7), origin=(*ORIGIN, 0.0), waypoints=wps,
                        participants=[Participant("d1", *ORIGIN)])


def test_a_point_auction_reads_and_hashes_alike_on_drones_that_predate_passes() -> None:
    wps = [Waypoint(f"w{i}", *offset(10.0 * i, 0.0), 20.0) for i in range(5)]
    start = _start(wps)
    wire = msgspec.msgpack.encode(start)
    assert _old_hash(wire) == start.spec_hash()
    old_wire = msgspec.msgpack.encode(msgspec.msgpack.decode(wire, type=_OldStart))
    assert msgspec.msgpack.decode(old_wire, type=StartAuction) == start


def test_a_pass_travels_with_its_end_and_older_drones_cannot_join_its_auction() -> None:
    line = _line("l", 0.0, 0.0, 80.0)
    start = _start([line, Waypoint("p", *offset(5.0, 5.0), 20.0)])
    wire = msgspec.msgpack.encode(start)
    assert msgspec.msgpack.decode(wire, type=StartAuction).waypoints[0].end == line.end
    assert _old_hash(wire) != start.spec_hash()


def test_an_auction_on_the_wire_defaults_to_the_products_plugin() -> None:
    decoded = msgspec.msgpack.decode(msgspec.msgpack.encode(
        {"auction": [1, "d1", 0], "origin": [*ORIGIN, 0.0], "waypoints": [],
         "participants": [["d1", *ORIGIN]]}), type=StartAuction)
    assert decoded.plugin == DEFAULT_PLUGIN == "minmax"


def test_a_pass_end_outside_wgs84_is_refused() -> None:
    bad = msgspec.msgpack.encode(["l", 47.0, 8.0, 20.0, [91.0, 8.0, 20.0]])
    with pytest.raises(msgspec.ValidationError):
        msgspec.msgpack.decode(bad, type=Waypoint)
