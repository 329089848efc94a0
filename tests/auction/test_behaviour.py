"""The Auction Behavior over SwarmLink's in-process transport, through the agent-facing API."""

from __future__ import annotations

import asyncio
import contextlib
import random
from collections.abc import AsyncIterator
from dataclasses import dataclass, field

import msgspec
import pytest

from auction.behaviour import AuctionBehaviour, AuctionEvent, AuctionFailed
from auction.costs import EuclideanCost
from auction.events import AuctionConverged, AuctionStarted
from auction.lockstep import run_lockstep
from auction.messages import Bid
from auction.model import Assignment, Participant, Waypoint
from auction.registry import COSTS, PLUGINS
from auction.run import CoreConfig
from auction.sga import greedy_reference
from auction.spec import prepare
from swarmlink import InProcNetwork, InProcNode
from tests.auction.instances import drones, waypoints

TIMEOUT_S = 20.0
SGA = "sga"  # these tests compare with the paper's rule computed centrally


@dataclass
class Fleet:
    network: InProcNetwork
    parts: list[Participant]
    wps: list[Waypoint]
    nodes: dict[str, InProcNode] = field(default_factory=dict)
    behaviours: dict[str, AuctionBehaviour] = field(default_factory=dict)
    events: dict[str, list[AuctionEvent]] = field(default_factory=dict)

    async def add(self, drone: str, **kw: object) -> AuctionBehaviour:
        node = self.network.node(drone)
        await node.start()
        beh = AuctionBehaviour(node.client(), **kw)  # type: ignore[arg-type]
        self.events[drone] = []
        beh.subscribe(self.events[drone].append)
        await beh.start()
        self.nodes[drone], self.behaviours[drone] = node, beh
        return beh

    def kill_on_round(self, drone: str, rnd: int) -> None:
        def die(msg: Bid, _sender: str) -> None:
            if msg.round >= rnd and drone in self.behaviours:
                self.behaviours.pop(drone).close()
                self.network.kill(drone)

        self.nodes[drone].client().register(Bid, die)

    def latest(self, drone: str) -> Assignment | None:
        got = [e.assignment for e in self.events[drone] if isinstance(e, AuctionConverged)]
        return got[-1] if got else None

    async def settled(self) -> Assignment:
        """Wait until every live drone holds the same latest assignment."""
        async with asyncio.timeout(TIMEOUT_S):
            while True:
                await self.network.settle()
                finals = {d: self.latest(d) for d in self.behaviours}
                if all(finals.values()) and len({a.digest for a in finals.values() if a}) == 1:
                    final = next(iter(finals.values()))
                    assert final is not None
                    return final
                await asyncio.sleep(0.01)


@pytest.fixture
async def fleet() -> AsyncIterator[Fleet]:
    rng = random.Random(11)
    f = Fleet(InProcNetwork(seed=3), drones(rng, 5, spread=True), waypoints(rng, 30))
    yield f
    for beh in f.behaviours.values():
        await beh.stop()
    for node in f.nodes.values():
        with contextlib.suppress(Exception):
            await node.stop()


def over_survivors(f: Fleet, final: Assignment) -> dict[str, tuple[str, ...]]:
    spec = prepare(next(b for b in f.behaviours.values()).core.current.spec.start,  # type: ignore[union-attr]
                   "x", None, PLUGINS, COSTS)
    ref = greedy_reference({m: spec.states[m] for m in final.members}, spec.enu, EuclideanCost())
    return {d: tuple(spec.waypoint_ids[i] for i in r) for d, r in ref.routes.items()}


async def start_all(f: Fleet, **kw: object) -> None:
    for p in f.parts:
        await f.add(p.id, **kw)
    await f.network.settle()


async def test_five_drones_agree_and_every_drone_hears_of_the_auction(fleet: Fleet) -> None:
    await start_all(fleet)
    got = await fleet.behaviours["d1"].run_auction(fleet.wps, fleet.parts, "initial", plugin=SGA)
    final = await fleet.settled()
    assert got == final and dict(final.routes) == over_survivors(fleet, final)
    for drone, events in fleet.events.items():
        started = [e for e in events if isinstance(e, AuctionStarted)]
        assert len(started) == 1 and started[0].reason == "initial", drone
        assert fleet.behaviours[drone].assignment == final
    assert sum(b.metrics.sent["auction.bid"] for b in fleet.behaviours.values()) == 5 * 30


async def test_a_drone_killed_mid_auction_leaves_the_survivors_agreed_without_it(
        fleet: Fleet) -> None:
    await start_all(fleet)
    fleet.kill_on_round("d3", 10)
    await fleet.behaviours["d1"].run_auction(fleet.wps, fleet.parts, "initial", plugin=SGA)
    final = await fleet.settled()
    assert final.excluded == ("d3",) and "d3" not in final.routes
    assert dict(final.routes) == over_survivors(fleet, final)


async def test_the_initiator_killed_mid_auction_changes_nothing_for_the_others(
        fleet: Fleet) -> None:
    await start_all(fleet)
    fleet.kill_on_round("d1", 4)
    task = asyncio.create_task(
        fleet.behaviours["d1"].run_auction(fleet.wps, fleet.parts, "x", plugin=SGA))
    final = await fleet.settled()
    task.cancel()
    with contextlib.suppress(asyncio.CancelledError):
        await task
    assert final.auction_id.initiator == "d1" and final.excluded == ("d1",)
    assert sorted(w for r in final.routes.values() for w in r) == sorted(w.id for w in fleet.wps)


async def test_two_simultaneous_starts_return_one_assignment_to_both(fleet: Fleet) -> None:
    await start_all(fleet)
    a, b = await asyncio.gather(
        fleet.behaviours["d4"].run_auction(fleet.wps, fleet.parts, "peer-lost", plugin=SGA),
        fleet.behaviours["d2"].run_auction(fleet.wps, fleet.parts, "peer-lost", plugin=SGA),
    )
    assert a == b and a.auction_id.initiator == "d2"
    assert await fleet.settled() == a


async def test_jitter_and_retransmitted_losses_do_not_change_the_result(fleet: Fleet) -> None:
    await start_all(fleet)
    clean = await fleet.behaviours["d1"].run_auction(fleet.wps, fleet.parts, "a", plugin=SGA)
    fleet.network.set_delay(0.0005, jitter_s=0.003)
    fleet.network.set_loss(0.05, retransmit_s=0.01)
    noisy = await fleet.behaviours["d5"].run_auction(fleet.wps, fleet.parts, "b", plugin=SGA)
    assert noisy.auction_id.epoch == clean.auction_id.epoch + 1
    assert dict(noisy.routes) == dict(clean.routes)


async def test_a_participant_that_joins_late_takes_part(fleet: Fleet) -> None:
    for p in fleet.parts[:4]:
        await fleet.add(p.id)
    await fleet.network.settle()
    task = asyncio.create_task(
        fleet.behaviours["d1"].run_auction(fleet.wps, fleet.parts, "x", plugin=SGA))
    await asyncio.sleep(0.05)
    await fleet.add("d5")
    got = await asyncio.wait_for(task, TIMEOUT_S)
    assert got.members == ("d1", "d2", "d3", "d4", "d5") and got.excluded == ()
    assert await fleet.settled() == got


async def test_a_fresher_own_state_shapes_only_that_drones_bids(fleet: Fleet) -> None:
    flat = msgspec.structs.replace(fleet.parts[1], battery_pct=25.0)  # nothing above reserve
    for p in fleet.parts:
        await fleet.add(p.id, my_state=(lambda: flat) if p.id == "d2" else None)
    await fleet.network.settle()
    got = await fleet.behaviours["d1"].run_auction(fleet.wps, fleet.parts, "x", plugin=SGA,
                                                   cost="energy")
    assert got.route("d2") == () and not got.unassigned


async def test_an_auction_that_cannot_finish_raises_auction_failed(fleet: Fleet) -> None:
    config = CoreConfig(auction_timeout_s=0.5, round_timeout_s=30.0, nudge_s=0.1)
    for p in fleet.parts[:3]:
        await fleet.add(p.id, config=config)
    await fleet.network.settle()
    fleet.network.partition([{"d1", "d2"}, {"d3"}])  # d3 is lost only after its lease (1 s)
    with pytest.raises(AuctionFailed, match="timed out"):
        await fleet.behaviours["d1"].run_auction(fleet.wps, fleet.parts[:3], "x", plugin=SGA)


async def test_a_bad_request_is_a_value_error_before_anything_is_sent(fleet: Fleet) -> None:
    await start_all(fleet)
    with pytest.raises(ValueError, match="unknown auction plugin"):
        await fleet.behaviours["d1"].run_auction(fleet.wps, fleet.parts, "x", plugin="nope")
    assert fleet.behaviours["d1"].metrics.messages_sent == 0


async def test_same_event_starts_collapse_to_the_lower_id_even_when_one_hears_first(
        fleet: Fleet) -> None:
    await start_all(fleet)
    first = await fleet.behaviours["d4"].run_auction(fleet.wps, fleet.parts, "x", plugin=SGA,
                                                      epoch=1)
    late = await fleet.behaviours["d5"].run_auction(fleet.wps, fleet.parts, "x", plugin=SGA,
                                                      epoch=1)
    assert late == first and fleet.behaviours["d5"].metrics.sent["auction.start"] == 0
    lower = await fleet.behaviours["d2"].run_auction(fleet.wps, fleet.parts, "x", plugin=SGA,
                                                      epoch=1)
    assert lower.auction_id.epoch == 1 and lower.auction_id.initiator == "d2"
    assert await fleet.settled() == lower


def minmax_over(f: Fleet, final: Assignment) -> dict[str, tuple[str, ...]]:
    spec = prepare(next(b for b in f.behaviours.values()).core.current.spec.start,  # type: ignore[union-attr]
                   "x", None, PLUGINS, COSTS)
    alloc = run_lockstep(PLUGINS["minmax"], spec, final.members).allocation
    return {d: tuple(spec.waypoint_ids[i] for i in r) for d, r in alloc.routes.items()}


async def test_the_default_plugin_agrees_in_a_few_rounds_of_one_bid_each(fleet: Fleet) -> None:
    await start_all(fleet)
    got = await fleet.behaviours["d1"].run_auction(fleet.wps, fleet.parts, "initial")
    final = await fleet.settled()
    assert got == final and dict(final.routes) == minmax_over(fleet, final)
    bids = sum(b.metrics.sent["auction.bid"] for b in fleet.behaviours.values())
    assert bids == 5 * final.rounds and final.rounds <= 8


async def test_the_default_plugin_survives_a_member_killed_mid_exchange(fleet: Fleet) -> None:
    await start_all(fleet)
    fleet.kill_on_round("d3", 1)
    await fleet.behaviours["d1"].run_auction(fleet.wps, fleet.parts, "initial")
    final = await fleet.settled()
    assert final.excluded == ("d3",) and "d3" not in final.routes
    assert dict(final.routes) == minmax_over(fleet, final)


async def test_the_default_plugin_ignores_jitter_and_retransmitted_losses(fleet: Fleet) -> None:
    await start_all(fleet)
    clean = await fleet.behaviours["d1"].run_auction(fleet.wps, fleet.parts, "a")
    fleet.network.set_delay(0.0005, jitter_s=0.003)
    fleet.network.set_loss(0.05, retransmit_s=0.01)
    noisy = await fleet.behaviours["d5"].run_auction(fleet.wps, fleet.parts, "b")
    assert dict(noisy.routes) == dict(clean.routes)
