"""A drone's coordination stack without a vehicle, for partition tests: the real knowledge base,
mission sync, fleet view, auction behaviour and coordinator on one SwarmLink node, and a
stand-in for flying that inspects the head of the drone's route when told to.

In-process tests build `HostDrone`s over an InProcNetwork. Network-namespace tests run
`python -m tests.partition.hosts ...` inside each namespace with a real Zenoh node; it takes
JSON commands on stdin and writes its status as JSON lines on stdout.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import sys
import time
from pathlib import Path
from typing import Any

from agent.config import parse_config
from agent.coordinator import Coordinator
from agent.fleet import FleetView
from agent.kb.facts import DroneFact, Facts, InspectionFact, MissionSpec
from agent.kb.store import KnowledgeBase
from agent.logs import configure_logging
from agent.sync import MissionSync
from auction.behaviour import AuctionBehaviour
from auction.model import Participant
from ground.pv_layout import pv_plant_layout
from swarmlink import SwarmLinkConfig, SwarmLinkNode
from swarmlink.client import Node

MAX_ATTEMPTS = 3
ORIGIN = pv_plant_layout(1, seed=1)[0]


def lab_mission(waypoints: int, seed: int = 1) -> MissionSpec:
    return MissionSpec.create("lab", "partition lab", 1.0, 20.0,
                              tuple(pv_plant_layout(waypoints, seed=seed)))


class HostDrone:
    """One drone's behaviours on `node`; `await start()`, then `stop()`."""

    def __init__(self, node: Node, data_dir: Path, *, policy: str, grace_s: float,
                 lease_ms: int, digest_interval_s: float = 0.5) -> None:
        self.node = node
        self.drone_id = node.self_id
        data_dir.mkdir(parents=True, exist_ok=True)
        self.kb = KnowledgeBase(data_dir / f"kb-{self.drone_id}.sqlite")
        config = parse_config({
            "drone_id": self.drone_id, "fleet_id": "lab", "fleet_secret_file": "unused",
            "data_dir": str(data_dir),
            "mission": {"partition_policy": policy, "partition_grace_s": grace_s,
                        "max_attempts": MAX_ATTEMPTS},
            "swarmlink": {"lease_ms": lease_ms},
        })
        client = node.client()
        self.sync = MissionSync(client, self.kb, digest_interval_s=digest_interval_s)
        self.fleet = FleetView(node.client())
        offset = sum(ord(c) for c in self.drone_id) * 1e-5
        me = Participant(self.drone_id, ORIGIN.lat - 2e-4, ORIGIN.lon - 2e-4 + offset, 0.0)
        self.behaviour = AuctionBehaviour(node.client(), my_state=lambda: me)
        self.coordinator = Coordinator(config=config, kb=self.kb, sync=self.sync,
                                       behaviour=self.behaviour, fleet=self.fleet,
                                       self_state=lambda: me)
        self._task: asyncio.Task[None] | None = None
        self._announcements: set[asyncio.Task[Facts]] = set()
        self.captures = 0
        self.kb.on_change(self._on_change)

    def _on_change(self, new: Facts) -> None:
        """Take part in each mission that arrives, as the agent's runtime announces it."""
        if new.spec is not None:
            task = asyncio.ensure_future(self.sync.publish(
                Facts(new.spec.mission_id, drones=(DroneFact(self.drone_id, 0),))))
            self._announcements.add(task)
            task.add_done_callback(self._announcements.discard)

    async def start(self) -> None:
        await self.sync.start()
        await self.behaviour.start()
        self._task = asyncio.create_task(self.coordinator.run(), name="coordinator")

    async def stop(self) -> None:
        for task in [self._task, *self._announcements]:
            if task is not None:
                task.cancel()
                await asyncio.gather(task, return_exceptions=True)
        await self.behaviour.stop()
        await self.sync.stop()
        self.kb.close()

    async def start_mission(self, spec: MissionSpec) -> None:
        """Hand the mission to the fleet through this drone, as an operator would."""
        await self.sync.publish(Facts(spec.mission_id, spec=spec))

    def route(self) -> list[str]:
        return self.kb.state.route_of(self.drone_id, MAX_ATTEMPTS)

    async def inspect_next(self, count: int = 1) -> list[str]:
        """Inspect (an accepted capture) the first `count` waypoints of this drone's route."""
        done = []
        for _ in range(count):
            route = self.route()
            if not route:
                break
            self.captures += 1
            fact = InspectionFact(route[0], self.drone_id, f"{self.drone_id}-{self.captures}",
                                  time.time(), (("sharpness", 0.9),))
            await self.sync.publish(Facts(self.kb.state.mission_id, inspections=(fact,)))
            done.append(route[0])
        return done

    def status(self) -> dict[str, Any]:
        state = self.kb.state
        return {
            "id": self.drone_id,
            "peers": sorted(self.node.peers),
            "mission": state.mission_id,
            "digest": state.digest() if state.spec else "",
            "remaining": state.remaining(MAX_ATTEMPTS),
            "route": self.route(),
            "inspections": {w: sorted({i.drone_id for i in state.inspections(w)})
                            for w in state.waypoints if state.inspections(w)},
            "owners": {w: a.drone_id for w in state.remaining(MAX_ATTEMPTS)
                       if (a := state.assignment(w)) is not None},
            "auctions": sorted([a.auction_id, a.reason, list(a.participants)]
                               for a in state.auctions()),
            "retired": {d: state.retired(d) for d in state.drones() if state.retired(d)},
        }


async def _serve(args: argparse.Namespace) -> None:
    config = SwarmLinkConfig(
        drone_id=args.id, fleet_id="lab", fleet_secret=bytes.fromhex(args.secret),
        listen=(args.listen,), connect=tuple(args.connect), lease_ms=args.lease_ms,
        zenoh_config=Path(args.zenoh_config) if args.zenoh_config else None,
    )
    loop = asyncio.get_running_loop()
    reader = asyncio.StreamReader()
    await loop.connect_read_pipe(lambda: asyncio.StreamReaderProtocol(reader), sys.stdin)
    async with SwarmLinkNode(config) as node:
        host = HostDrone(node, Path(args.data_dir), policy=args.policy, grace_s=args.grace,
                         lease_ms=args.lease_ms)
        await host.start()
        reporter = asyncio.create_task(_report(host))
        try:
            while line := await reader.readline():
                command = json.loads(line)
                if command["op"] == "mission":
                    await host.start_mission(lab_mission(command["waypoints"]))
                elif command["op"] == "inspect":
                    await host.inspect_next(command.get("n", 1))
                _emit(host.status())
        finally:
            reporter.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await reporter
            await host.stop()


async def _report(host: HostDrone) -> None:
    while True:
        _emit(host.status())
        await asyncio.sleep(0.1)


def _emit(status: dict[str, Any]) -> None:
    sys.stdout.write(json.dumps(status) + "\n")
    sys.stdout.flush()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--id", required=True)
    p.add_argument("--listen", required=True)
    p.add_argument("--connect", action="append", default=[])
    p.add_argument("--policy", default="optimistic")
    p.add_argument("--grace", type=float, default=60.0)
    p.add_argument("--lease-ms", type=int, default=500)
    p.add_argument("--data-dir", required=True)
    p.add_argument("--secret", required=True, help="fleet secret, hex")
    p.add_argument("--zenoh-config", default="", help="a Zenoh json5 file")
    args = p.parse_args()
    configure_logging("json")  # stderr: stdout carries the status lines
    asyncio.run(_serve(args))


if __name__ == "__main__":
    main()
