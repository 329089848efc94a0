"""The coordinator over the in-process transport: one auction per event, recorded in every KB;
work nobody can take reported stranded once, then waiting or failed as configured."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator
from dataclasses import dataclass
from pathlib import Path

import pytest

from agent.config import AgentConfig, parse_config
from agent.coordinator import Coordinator
from agent.fleet import FleetView
from agent.kb.facts import DroneFact, Facts, MissionSpec
from agent.kb.store import KnowledgeBase
from agent.sync import MissionSync
from auction.behaviour import AuctionBehaviour
from auction.model import Participant
from ground.pv_layout import pv_plant_layout
from swarmlink import InProcNetwork, InProcNode
from tests.support import eventually

WAYPOINTS = tuple(pv_plant_layout(12, seed=1))
SPEC = MissionSpec.create("fleet", "test", 1.0, 20.0, WAYPOINTS)


@dataclass
class Drone:
    drone_id: str
    node: InProcNode
    kb: KnowledgeBase
    sync: MissionSync
    behaviour: AuctionBehaviour
    coordinator: Coordinator
    task: asyncio.Task[None] | None = None

    def route(self) -> list[str]:
        return self.kb.state.route_of(self.drone_id, 3)


def config(drone_id: str, policy: str, on_stranded: str = "wait") -> AgentConfig:
    return parse_config({
        "drone_id": drone_id, "fleet_id": "fleet", "fleet_secret_file": "x", "data_dir": "x",
        "mission": {"partition_policy": policy, "partition_grace_s": 2.0,
                    "on_stranded": on_stranded},
        "swarmlink": {"lease_ms": 200},
    })


async def start_drone(network: InProcNetwork, tmp: Path, drone_id: str, policy: str,
                      on_stranded: str = "wait") -> Drone:
    node = network.node(drone_id, lease_ms=200)
    await node.start()
    kb = KnowledgeBase(tmp / f"kb-{drone_id}.sqlite")
    sync = MissionSync(node.client(), kb, digest_interval_s=0.2)
    fleet = FleetView(node.client())
    lat, lon = WAYPOINTS[0].lat - 0.0002, WAYPOINTS[0].lon - 0.0002 + int(drone_id) * 1e-5
    me = Participant(drone_id, lat, lon, 0.0)
    behaviour = AuctionBehaviour(node.client(), my_state=lambda: me)
    coordinator = Coordinator(config=config(drone_id, policy, on_stranded), kb=kb, sync=sync,
                              behaviour=behaviour, fleet=fleet, self_state=lambda: me)
    await sync.start()
    await behaviour.start()
    drone = Drone(drone_id, node, kb, sync, behaviour, coordinator)
    drone.task = asyncio.create_task(coordinator.run())
    return drone


async def stop_drone(drone: Drone) -> None:
    if drone.task is not None:
        drone.task.cancel()
        await asyncio.gather(drone.task, return_exceptions=True)
    await drone.behaviour.stop()
    await drone.sync.stop()
    await drone.node.stop()
    drone.kb.close()


@pytest.fixture
async def fleet(tmp_path: Path) -> AsyncIterator[tuple[InProcNetwork, dict[str, Drone]]]:
    network = InProcNetwork()
    drones = {d: await start_drone(network, tmp_path, d, "optimistic") for d in ("1", "2", "3")}
    try:
        yield network, drones
    finally:
        for drone in drones.values():
            await stop_drone(drone)


def all_assigned_once(drones: list[Drone]) -> bool:
    routes = [w for d in drones for w in d.route()]
    return sorted(routes) == sorted(w.id for w in WAYPOINTS)


async def test_a_mission_is_allocated_once_and_every_kb_agrees(
    fleet: tuple[InProcNetwork, dict[str, Drone]],
) -> None:
    _, drones = fleet
    await drones["1"].sync.publish(Facts(SPEC.mission_id, spec=SPEC))
    assert await eventually(lambda: all(all_assigned_once([d]) or d.kb.state.auctions()
                                        for d in drones.values()))
    assert await eventually(lambda: len({d.kb.state.digest() for d in drones.values()}) == 1)
    assert all_assigned_once(list(drones.values()))
    assert len({a.auction_id for a in drones["2"].kb.state.auctions()}) == 1


async def test_a_lost_drone_s_route_goes_to_the_survivors_and_a_rejoin_rebalances(
    fleet: tuple[InProcNetwork, dict[str, Drone]], tmp_path: Path,
) -> None:
    network, drones = fleet
    await drones["1"].sync.publish(Facts(SPEC.mission_id, spec=SPEC))
    assert await eventually(lambda: all(d.kb.state.auctions() for d in drones.values()))
    network.partition([{"1", "2"}, {"3"}])
    survivors = [drones["1"], drones["2"]]
    assert await eventually(lambda: all_assigned_once(survivors)
                            and all(d.kb.state.digest() == survivors[0].kb.state.digest()
                                    for d in survivors))
    network.heal()
    assert await eventually(lambda: len({d.kb.state.digest() for d in drones.values()}) == 1)
    assert await eventually(
        lambda: any("3" in a.participants for a in drones["1"].kb.state.auctions()
                    if "joined" in a.reason))
    assert all_assigned_once(list(drones.values()))


async def retire_two_and_lose_the_third(network: InProcNetwork, drones: dict[str, Drone]) -> None:
    await drones["1"].sync.publish(Facts(SPEC.mission_id, spec=SPEC))
    assert await eventually(lambda: all(d.kb.state.auctions() for d in drones.values()))
    for d in ("2", "3"):
        await drones[d].sync.publish(Facts(SPEC.mission_id, drones=(
            DroneFact(d, 0, "bad camera: 3 captures in a row rejected"),)))
    assert await eventually(lambda: all_assigned_once([drones["1"]]))  # the hand-offs went to 1
    network.partition([{"1"}, {"2", "3"}])


async def test_work_nobody_can_take_is_reported_stranded_once_and_waits(tmp_path: Path) -> None:
    network = InProcNetwork()
    drones = {d: await start_drone(network, tmp_path, d, "optimistic") for d in ("1", "2", "3")}
    try:
        await retire_two_and_lose_the_third(network, drones)
        side = [drones["2"], drones["3"]]
        assert await eventually(lambda: all(d.coordinator.stranded is not None for d in side))
        stranded = drones["2"].coordinator.stranded
        assert stranded is not None and set(stranded.work) == set(
            drones["2"].kb.state.remaining(3))
        auctions = len(drones["2"].kb.state.auctions())
        await asyncio.sleep(2.5)  # longer than the periodic check: nothing is re-tried
        assert len(drones["2"].kb.state.auctions()) == auctions
        assert drones["2"].kb.state.remaining(3)  # waits for a drone to join
    finally:
        for drone in drones.values():
            await stop_drone(drone)


async def test_with_on_stranded_fail_the_mission_ends_with_the_work_failed(
    tmp_path: Path,
) -> None:
    network = InProcNetwork()
    drones = {d: await start_drone(network, tmp_path, d, "optimistic", on_stranded="fail")
              for d in ("1", "2", "3")}
    try:
        await retire_two_and_lose_the_third(network, drones)
        state = drones["3"].kb.state
        assert await eventually(lambda: not state.remaining(3))
        failed = [s for s in state.statuses(3) if s.state.value == "failed"]
        assert failed and all(any(r.startswith("stranded: no live drone can take it")
                                  for r in s.reasons) for s in failed)
    finally:
        for drone in drones.values():
            await stop_drone(drone)
