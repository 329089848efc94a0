"""The in-process lab fleet of an offline auction run: every participant's real Auction
Behavior on one InProcNetwork, kills injected at a bid round or an agreement step."""

from __future__ import annotations

import asyncio
import functools
import time
from collections.abc import Sequence

from auction.behaviour import AuctionBehaviour, AuctionEvent, AuctionFailed
from auction.events import AuctionConverged, AuctionEnded, AuctionStarted
from auction.messages import AuctionDigest, Bid
from auction.model import Participant, Waypoint
from auctionlab.events import AnyLabEvent, Converged, Ended, Exited, Failed, PeerChanged, Started
from auctionlab.request import RunRequest
from swarmlink import InProcNetwork, InProcNode, MembershipEvent


class InProcLabFleet:
    """N behaviours on N in-process SwarmLink nodes in this event loop."""

    def __init__(self, request: RunRequest) -> None:
        self.request = request
        self.events: asyncio.Queue[AnyLabEvent] = asyncio.Queue()
        self.network = InProcNetwork(seed=0)
        self.nodes: dict[str, InProcNode] = {}
        self.behaviours: dict[str, AuctionBehaviour] = {}
        self.killed: set[str] = set()
        self._tasks: set[asyncio.Task[None]] = set()
        self._kills = dict(request.kills)

    async def start(self) -> None:
        req = self.request
        for d in req.drones:
            node = self.network.node(d.id, lease_ms=req.lease_ms)
            await node.start()
            self.nodes[d.id] = node
        for d in req.drones:
            beh = AuctionBehaviour(self.nodes[d.id].client(), config=req.core,
                                   plugins=None, costs=None)
            beh.subscribe(functools.partial(self._report, d.id))
            self.nodes[d.id].client().on_membership(functools.partial(self._membership, d.id))
            self.behaviours[d.id] = beh
            at = self._kills.get(d.id)
            if isinstance(at, int):
                self.nodes[d.id].client().register(Bid, functools.partial(self._bid, d.id, at))
            elif at == "digest":
                self.nodes[d.id].client().register(
                    AuctionDigest, functools.partial(self._digest, d.id))
            await beh.start()
        await self.network.settle()

    def _membership(self, who: str, event: MembershipEvent) -> None:
        self.events.put_nowait(PeerChanged(drone=who, t=time.monotonic(), kind=event.kind,
                                           peer=event.peer))

    def _bid(self, who: str, kill_round: int, msg: Bid, _sender: str) -> None:
        if msg.round >= kill_round:
            self._kill(who)

    def _digest(self, who: str, _msg: AuctionDigest, _sender: str) -> None:
        self._kill(who)

    def _report(self, who: str, ev: AuctionEvent) -> None:
        sent = self.behaviours[who].metrics.messages_sent
        now = time.monotonic()
        if isinstance(ev, AuctionStarted):
            self.events.put_nowait(Started(drone=who, t=now, sent=sent))
            if self._kills.get(who) == "start":
                self._kill(who)
        elif isinstance(ev, AuctionConverged):
            self.events.put_nowait(Converged.of(who, ev.assignment, now, sent))
            if self._kills.get(who) == "agreed":
                self._kill(who)
        elif isinstance(ev, AuctionEnded):
            self.events.put_nowait(Ended.of(who, ev, now, sent))

    def _kill(self, who: str) -> None:
        if who in self.killed:
            return
        self.killed.add(who)
        self.behaviours[who].close()
        self.network.kill(who)
        self.events.put_nowait(Exited(drone=who, t=time.monotonic()))

    def go(self, drones: Sequence[str], waypoints: Sequence[Waypoint],
           participants: Sequence[Participant], reason: str, epoch: int) -> None:
        for d in drones:
            if d in self.killed:
                continue
            task = asyncio.get_running_loop().create_task(
                self._run(d, list(waypoints), list(participants), reason, epoch))
            self._tasks.add(task)
            task.add_done_callback(self._tasks.discard)

    async def _run(self, d: str, waypoints: list[Waypoint], participants: list[Participant],
                   reason: str, epoch: int) -> None:
        try:
            await self.behaviours[d].run_auction(waypoints, participants, reason,
                                                 plugin=self.request.plugin,
                                                 cost=self.request.cost, epoch=epoch,
                                                 sorties=self.request.sorties)
        except (AuctionFailed, ValueError) as exc:
            self.events.put_nowait(Failed(drone=d, t=time.monotonic(), error=str(exc)))

    def alive(self) -> set[str]:
        return set(self.nodes) - self.killed

    async def finish(self) -> dict[str, int]:
        return {d: b.metrics.messages_sent for d, b in self.behaviours.items()}

    async def close(self) -> None:
        for task in list(self._tasks):
            task.cancel()
        for d, beh in self.behaviours.items():
            await beh.stop()
            if d not in self.killed:
                await self.nodes[d].stop()
