"""Partitions over the in-process transport: five drones' real coordinators split 3|2 (or one
drone alone), keep working on each side under each policy, and merge when the link heals."""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator, Collection
from pathlib import Path

from agent.kb.facts import InspectionFact
from swarmlink import InProcNetwork
from tests.partition.hosts import HostDrone, lab_mission
from tests.support import eventually

SPEC = lab_mission(20)
IDS = ("1", "2", "3", "4", "5")
SIDE_A, SIDE_B = {"1", "2", "3"}, {"4", "5"}
LEASE_MS = 200


@contextlib.asynccontextmanager
async def fleet(tmp: Path, policy: str, grace_s: float = 60.0
                ) -> AsyncIterator[tuple[InProcNetwork, dict[str, HostDrone]]]:
    """Five drones on one in-process network, the mission allocated and known to all."""
    network = InProcNetwork(seed=8)
    nodes = [network.node(d, lease_ms=LEASE_MS) for d in IDS]
    drones: dict[str, HostDrone] = {}
    try:
        for node in nodes:
            await node.start()
            drones[node.self_id] = HostDrone(node, tmp, policy=policy, grace_s=grace_s,
                                             lease_ms=LEASE_MS, digest_interval_s=0.2)
            await drones[node.self_id].start()
        await drones["1"].start_mission(SPEC)
        assert await eventually(lambda: all(d.kb.state.auctions() for d in drones.values())
                                and agreed(drones.values()))
        yield network, drones
    finally:
        for drone in drones.values():
            await drone.stop()
        for node in nodes:
            await node.stop()


def agreed(drones: Collection[HostDrone]) -> bool:
    return len({d.kb.state.digest() for d in drones}) == 1


def auction_ids(drone: HostDrone) -> set[str]:
    return {a.auction_id for a in drone.kb.state.auctions()}


def auctions_since(drones: dict[str, HostDrone], before: set[str]) -> list[tuple[str, str]]:
    """(auction id, reason) of every auction any drone knows that is not in `before`."""
    return sorted({(a.auction_id, a.reason) for d in drones.values()
                   for a in d.kb.state.auctions() if a.auction_id not in before})


def side_owns_all_it_knows(drones: dict[str, HostDrone], side: set[str]) -> bool:
    """In each of `side`'s views, every remaining waypoint belongs to a drone of `side`."""
    for d in side:
        state = drones[d].kb.state
        for w in state.remaining(3):
            owner = state.assignment(w)
            if owner is None or owner.drone_id not in side:
                return False
    return True


async def split(network: InProcNetwork, drones: dict[str, HostDrone],
                groups: list[set[str]]) -> None:
    network.partition(groups)
    assert await eventually(lambda: all(
        set(drones[d].fleet.alive()) == g - {d} for g in groups for d in g), 5.0)


async def heal_and_merge(network: InProcNetwork, drones: dict[str, HostDrone],
                         before: set[str]) -> set[str]:
    """Heal, wait for one auction over the merged fleet and equal knowledge; its ids."""
    network.heal()

    def rejoined() -> bool:
        state = drones["1"].kb.state
        merged = [a for a in state.auctions()
                  if a.auction_id not in before and set(a.participants) == set(IDS)]
        return bool(merged) or not state.remaining(3)

    assert await eventually(lambda: rejoined() and agreed(drones.values()), 20.0)
    await asyncio.sleep(1.0)  # room for a second, unwanted auction to show up
    assert await eventually(lambda: agreed(drones.values()), 10.0)
    return auction_ids(drones["1"]) - before


async def work(drones: dict[str, HostDrone], count: int) -> list[InspectionFact]:
    """Every drone inspects the head of its route `count` times; the accepted captures."""
    done = []
    for drone in drones.values():
        for w in await drone.inspect_next(count):
            done += [i for i in drone.kb.state.inspections(w) if i.drone_id == drone.drone_id]
    return done


async def test_conservative_heal_within_grace_duplicates_nothing(tmp_path: Path) -> None:
    async with fleet(tmp_path, "conservative", grace_s=30.0) as (network, drones):
        before = auction_ids(drones["1"])
        await split(network, drones, [SIDE_A, SIDE_B])
        made = await work(drones, 2)
        await asyncio.sleep(1.0)
        assert auctions_since(drones, before) == [], "re-auctioned within the grace period"
        new = await heal_and_merge(network, drones, before)
        state = drones["4"].kb.state
        assert all(f in state.inspections(f.waypoint_id) for f in made)
        assert all(len(state.inspections(w)) <= 1 for w in state.waypoints)
        assert len(new) <= 1  # one re-auction over the merged fleet (none if all is done)


async def test_conservative_takes_the_lost_side_s_work_only_after_the_grace(
    tmp_path: Path,
) -> None:
    async with fleet(tmp_path, "conservative", grace_s=2.0) as (network, drones):
        before = auction_ids(drones["1"])
        await split(network, drones, [SIDE_A, SIDE_B])
        await asyncio.sleep(0.8)
        assert auctions_since(drones, before) == []
        assert await eventually(lambda: side_owns_all_it_knows(drones, SIDE_A)
                                and side_owns_all_it_knows(drones, SIDE_B), 10.0)
        for side in (SIDE_A, SIDE_B):
            assert agreed([drones[d] for d in side])
            for d in side:
                new = [a for a in drones[d].kb.state.auctions() if a.auction_id not in before]
                assert all(set(a.participants) <= side for a in new)
        await heal_and_merge(network, drones, before)
        routes = sorted(w for d in drones.values() for w in d.route())
        assert routes == sorted(drones["1"].kb.state.remaining(3))


async def test_optimistic_sides_take_all_work_at_once_and_merge_keeps_every_capture(
    tmp_path: Path,
) -> None:
    async with fleet(tmp_path, "optimistic") as (network, drones):
        before = auction_ids(drones["1"])
        await split(network, drones, [SIDE_A, SIDE_B])
        assert await eventually(lambda: side_owns_all_it_knows(drones, SIDE_A)
                                and side_owns_all_it_knows(drones, SIDE_B), 10.0)
        made = await work(drones, 3)
        new = await heal_and_merge(network, drones, before)
        state = drones["2"].kb.state
        for fact in made:  # nobody's work is lost, the side thought dead included
            assert fact in state.inspections(fact.waypoint_id)
        twice = [w for w in state.waypoints if len(state.inspections(w)) > 1]
        assert len(twice) <= len(made) // 2
        rejoin = [a for a in state.auctions() if a.auction_id in new
                  and set(a.participants) == set(IDS)]
        assert len(rejoin) <= 1
        routes = sorted(w for d in drones.values() for w in d.route())
        assert routes == sorted(state.remaining(3))


async def test_a_drone_isolated_alone_keeps_working_and_merges_back(tmp_path: Path) -> None:
    async with fleet(tmp_path, "optimistic") as (network, drones):
        before = auction_ids(drones["1"])
        await split(network, drones, [{"1", "2", "3", "4"}, {"5"}])
        assert await eventually(lambda: side_owns_all_it_knows(drones, {"5"}), 10.0)
        alone = await drones["5"].inspect_next(3)
        assert len(alone) == 3
        await heal_and_merge(network, drones, before)
        for d in drones.values():
            state = d.kb.state
            assert all("5" in state.status(w, 3).inspected_by for w in alone)
            assert not state.retired("5")
        joined = [a for a in drones["5"].kb.state.auctions()
                  if a.auction_id not in before and "5" in a.participants
                  and len(a.participants) == len(IDS)]
        assert joined or not drones["5"].kb.state.remaining(3)
