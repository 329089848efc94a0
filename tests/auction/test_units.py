"""Small pure parts: ordering rules, the sga rule and its costs, messages on the wire, scope."""

from __future__ import annotations

import msgspec
import numpy as np
import pytest

from auction.costs import DroneState, EnergyAwareCost, EuclideanCost
from auction.messages import MESSAGE_TYPES, Bid, StartAuction
from auction.model import Assignment, AuctionId, Participant, Waypoint, sort_drones
from auction.scope import merge_routes, plan_reauction
from auction.sga import greedy_reference
from swarmlink.messages import MessageRegistry
from tests.auction.instances import ORIGIN, offset


def test_drone_ids_order_numbers_as_numbers() -> None:
    assert sort_drones(["d10", "d2", "d1", "a", "d02"]) == ("a", "d1", "d02", "d2", "d10")


def test_auction_priority_newer_epoch_then_lower_initiator_then_newer_stamp() -> None:
    assert AuctionId(3, "d9").supersedes(AuctionId(2, "d1"))
    assert AuctionId(2, "d2").supersedes(AuctionId(2, "d10"))
    assert AuctionId(2, "d2", 5).supersedes(AuctionId(2, "d2", 4))
    assert not AuctionId(2, "d2").supersedes(AuctionId(2, "d2"))


def _state(name: str, x: float, y: float, **kw: float) -> DroneState:
    return DroneState(name, (x, y, 0.0), (x, y, 0.0), **kw)


def test_sga_ties_go_to_the_lower_drone_id_and_each_round_claims_one_waypoint() -> None:
    enu = np.array([[10.0, 0.0, 0.0], [-10.0, 0.0, 0.0], [0.0, 30.0, 0.0]])
    states = {"d10": _state("d10", 0, 0), "d2": _state("d2", 0, 0)}
    alloc = greedy_reference(states, enu, EuclideanCost())
    # round 1: both bid 10 m for waypoint 0 -> d2 (lower id); round 2: d10 bids 10 m for
    # waypoint 1, d2 bids 20 m for it -> d10; round 3: d2 is 31.6 m, d10 31.6 m -> d2
    assert alloc.routes == {"d2": (0, 2), "d10": (1,)}


def test_energy_cost_allows_only_what_leaves_the_reserve_for_the_way_home() -> None:
    # 60 % battery, 20 % reserve, 100 s at 10 m/s: 400 m of range
    s = _state("d1", 0, 0, battery_pct=60.0, reserve_pct=20.0, endurance_s=100.0, speed_m_s=10.0)
    targets = np.array([[150.0, 0.0, 0.0], [250.0, 0.0, 0.0]])
    costs = EnergyAwareCost().costs(s, targets)
    assert costs[0] == pytest.approx(150.0) and np.isinf(costs[1])
    tired = DroneState(s.drone_id, s.position, s.home, 60.0, 10.0, 100.0, 20.0, travelled_m=150)
    assert np.isinf(EnergyAwareCost().costs(tired, targets[:1])).all()


def test_messages_survive_the_swarmlink_registry_and_bad_ones_are_refused() -> None:
    reg = MessageRegistry()
    for t in MESSAGE_TYPES:
        reg.add(t)
    wps = [Waypoint(f"r{i:03d}-p{i % 50:02d}", 47.0 + i * 1e-5, 8.0, 20.0) for i in range(1000)]
    start = StartAuction(auction=AuctionId(1, "d1", 123), origin=(47.0, 8.0, 0.0),
                         waypoints=wps, participants=[Participant("d1", 47.0, 8.0)])
    payload = reg.encode(start)
    assert len(payload) < 60_000, "a 1000-point auction is under 60 kB"
    assert reg.decode(start.TYPE, start.VERSION, payload) == start
    bid = Bid(auction=start.auction, spec=start.spec_hash(), excluded=[], round=0,
              bidder="d1", waypoint=None, cost=3.0)
    with pytest.raises(ValueError, match="both a waypoint and a cost"):
        reg.decode(bid.TYPE, bid.VERSION, reg.encode(bid))
    twice = msgspec.structs.replace(start, waypoints=[wps[0], wps[0]])
    with pytest.raises(ValueError, match="appears twice"):
        reg.decode(twice.TYPE, twice.VERSION, reg.encode(twice))
    far = msgspec.structs.replace(start, waypoints=[Waypoint("x", 91.0, 0.0)])
    with pytest.raises(msgspec.ValidationError):
        reg.decode(far.TYPE, far.VERSION, reg.encode(far))


def _wp(name: str, north: float, east: float) -> Waypoint:
    return Waypoint(name, *offset(north, east), 0.0)


def test_orphaned_scope_auctions_only_the_lost_drones_work_from_the_route_ends() -> None:
    remaining = [_wp("a", 0, 100), _wp("b", 0, 200), _wp("c", 100, 0), _wp("d", 200, 0)]
    routes = {"d1": ["a", "b"], "d2": ["c", "d"]}
    d1 = Participant("d1", *ORIGIN, endurance_s=100.0, speed_m_s=10.0)
    plan = plan_reauction("orphaned", remaining, routes, [d1], lost=["d2"])
    assert [w.id for w in plan.waypoints] == ["c", "d"]
    moved = plan.participants[0]
    assert (moved.lat, moved.lon) == (remaining[1].lat, remaining[1].lon)
    assert moved.home_position == (d1.lat, d1.lon, d1.alt_m)
    assert moved.battery_pct == pytest.approx(100.0 - 100.0 * 200.0 / 1000.0, abs=0.5)
    result = Assignment(AuctionId(2, "d1"), {"d1": ("c", "d")}, (), ("d1",), (), "x", 2, "")
    assert merge_routes("orphaned", routes, result, lost=["d2"]) == {"d1": ("a", "b", "c", "d")}
    everything = plan_reauction("remaining", remaining, routes, [d1], lost=["d2"])
    assert len(everything.waypoints) == 4 and everything.participants == [d1]
    assert merge_routes("remaining", routes, result, ["d2"]) == {"d1": ("c", "d")}
