"""Offline auction runs: N simulated participants run the real Auction Behavior, in-process or as
Zenoh processes on loopback, optionally with kills, and the allocation is measured.

`run_auction_offline(request, transport)` is what `pvswarm auction run` and the benchmark
call. A lab fleet (`auctionlab/inproc.py`, `auctionlab/zenoh_fleet.py`) reports typed events
(`auctionlab/events.py`), so one orchestration serves both transports. A drone killed after
its fleet agreed leaves routes to nobody: then the survivors re-auction them as the agent
would (scope policy), and the result combines both auctions.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import msgspec

from auction.geo import LocalFrame
from auction.model import Participant, Waypoint, sort_drones
from auction.passes import route_length_m
from auction.scope import merge_routes, plan_reauction
from auctionlab.events import (
    Converged,
    Ended,
    Exited,
    LabFleet,
    PeerChanged,
    Started,
)
from auctionlab.inproc import InProcLabFleet
from auctionlab.request import KILL_MOMENTS, KillAt, RunRequest, Transport, fleet_at, fleet_spread
from auctionlab.zenoh_fleet import ZenohLabFleet

__all__ = [
    "KILL_MOMENTS", "KillAt", "RunRequest", "RunResult", "Transport", "fleet_at", "fleet_spread",
    "route_lengths", "run_auction_offline", "run_with_fleet",
]


@dataclass
class RunResult:
    plugin: str
    transport: str
    drone_ids: list[str]
    waypoints: int
    routes: dict[str, list[str]]
    unassigned: list[str]
    distances_m: dict[str, float]
    messages: int
    rounds: int
    converged: bool
    agreed: bool
    wall_s: float
    auction_id: str = ""
    digest: str = ""
    killed: list[str] = field(default_factory=list)
    excluded: list[str] = field(default_factory=list)
    auctions: int = 0
    detail: str = ""

    @property
    def total_distance_m(self) -> float:
        return sum(self.distances_m.values())

    @property
    def makespan_m(self) -> float:
        return max(self.distances_m.values(), default=0.0)

    def to_json(self) -> dict[str, Any]:
        return {
            "plugin": self.plugin, "transport": self.transport,
            "drones": len(self.drone_ids), "drone_ids": self.drone_ids,
            "waypoints": self.waypoints, "routes": self.routes, "unassigned": self.unassigned,
            "total_distance_m": round(self.total_distance_m, 2),
            "makespan_m": round(self.makespan_m, 2),
            "distance_m": {d: round(v, 2) for d, v in self.distances_m.items()},
            "messages": self.messages, "rounds": self.rounds, "converged": self.converged,
            "agreed": self.agreed, "wall_s": round(self.wall_s, 4),
            "auction_id": self.auction_id, "digest": self.digest, "killed": self.killed,
            "excluded": self.excluded, "auctions": self.auctions, "detail": self.detail,
        }


def route_lengths(
    routes: dict[str, list[str]], waypoints: Sequence[Waypoint], starts: dict[str, Participant]
) -> dict[str, float]:
    """Each route's length from its drone's start through its waypoints (passes flown by the
    direction rule, their own length counted), no return (metres)."""
    by_id = {w.id: w for w in waypoints}
    lat0 = min([w.lat for w in waypoints] + [s.lat for s in starts.values()])
    lon0 = min([w.lon for w in waypoints] + [s.lon for s in starts.values()])
    frame = LocalFrame(lat0, lon0, 0.0)
    out = {}
    for drone, route in routes.items():
        s = starts[drone]
        out[drone] = route_length_m(frame, (s.lat, s.lon, s.alt_m), [by_id[w] for w in route])
    return out


@dataclass
class _Agreement:
    final: Converged | None
    survivors_agree: bool
    done_at: float
    detail: str = ""
    sent: dict[str, int] = field(default_factory=dict)


NOBODY_STARTED = "every starter died before any drone heard of its auction"


async def _await_agreement(fleet: LabFleet, deadline: float, after: Converged | None, *,
                           starters: Sequence[str] = (),
                           quiet_s: float = 0.3, orphan_grace_s: float = 2.0) -> _Agreement:
    """Consume events until every surviving drone holds the same latest assignment of a newer
    auction than `after`, knows of every death, and nothing changed for `quiet_s`; or, when
    every one of `starters` died and no survivor joined an auction for `orphan_grace_s`,
    report NOBODY_STARTED."""
    started: set[str] = set()
    latest: dict[str, Converged] = {}
    failed: dict[str, str] = {}
    lost: dict[str, set[str]] = {}
    dead: set[str] = set()
    sent: dict[str, int] = {}
    last_change = time.monotonic()
    while True:
        alive = fleet.alive()
        finals = [latest.get(d) for d in alive]
        settled = all(f is not None for f in finals) and len(
            {(f.auction_id, f.digest) for f in finals if f is not None}) == 1
        heard = all(dead <= lost.get(d, set()) | {d} for d in alive)
        if settled and heard and time.monotonic() - last_change >= quiet_s:
            final = finals[0]
            assert final is not None
            done = max(f.t for f in finals if f is not None)
            return _Agreement(final, True, done, sent=sent)
        orphaned = starters and set(starters) <= dead and not started & alive
        if orphaned and time.monotonic() - last_change >= orphan_grace_s:
            return _Agreement(None, False, time.monotonic(), NOBODY_STARTED, sent=sent)
        if alive and all(d in failed for d in alive):
            return _Agreement(None, False, time.monotonic(), "; ".join(
                f"{d}: {failed[d]}" for d in sorted(failed)), sent=sent)
        remaining = deadline - time.monotonic()
        if remaining <= 0 or not alive:
            return _Agreement(None, False, time.monotonic(), "timed out waiting for agreement",
                              sent=sent)
        try:
            ev = await asyncio.wait_for(fleet.events.get(), timeout=min(quiet_s, remaining))
        except TimeoutError:
            continue
        last_change = time.monotonic()
        who = ev.drone
        if isinstance(ev, Started | Converged | Ended):
            sent[who] = ev.sent
        if isinstance(ev, Started):
            started.add(who)
        elif isinstance(ev, Converged) and (
                after is None or ev.auction_id.supersedes(after.auction_id)):
            latest[who] = ev
            failed.pop(who, None)
        elif isinstance(ev, Ended) and ev.status == "failed" and not ev.successor:
            failed[who] = ev.detail
        elif isinstance(ev, PeerChanged) and ev.kind == "lost":
            lost.setdefault(who, set()).add(ev.peer)
        elif isinstance(ev, Exited):
            dead.add(who)


async def run_with_fleet(request: RunRequest, fleet: LabFleet, transport: str) -> RunResult:
    ids = list(sort_drones(d.id for d in request.drones))
    starts = {d.id: d for d in request.drones}
    all_ids = [w.id for w in request.waypoints]
    await fleet.start()
    began = time.monotonic()
    deadline = began + request.timeout_s
    fleet.go(request.first_starters, request.waypoints, request.drones, "initial", 1)
    first = await _await_agreement(fleet, deadline, None, starters=request.first_starters)
    if first.detail == NOBODY_STARTED:  # the survivors notice the loss and start it themselves
        alive = [d for d in request.drones if d.id in fleet.alive()]
        fleet.go([d.id for d in alive], request.waypoints, alive, "peer-lost", 1)
        first = await _await_agreement(fleet, deadline, None)
    auctions, result = 1, first
    final = first.final
    routes: dict[str, list[str]] = {}
    if final is not None:
        routes = {d: list(r) for d, r in final.routes.items()}
        dead = set(ids) - fleet.alive()
        orphaned = sorted(d for d in dead if routes.get(d))
        if orphaned:
            survivors = [starts[d] for d in ids if d in fleet.alive()]
            plan = plan_reauction(request.scope, request.waypoints, routes, survivors, orphaned)
            fleet.go([d.id for d in survivors], plan.waypoints, plan.participants, "peer-lost",
                     final.auction_id.epoch + 1)
            result = await _await_agreement(fleet, deadline, final)
            auctions += 1
            if result.final is not None:
                follow = result.final
                merged = merge_routes(request.scope, routes, follow.assignment(), orphaned)
                routes = {d: list(r) for d, r in merged.items()}
                final = msgspec.structs.replace(
                    follow, rounds=final.rounds + follow.rounds, excluded=final.excluded)
            else:
                final = None
    wall = (result.done_at if result.final is not None else time.monotonic()) - began
    killed = sorted(set(ids) - fleet.alive())
    sent = await fleet.finish()
    messages = sum({**first.sent, **result.sent, **sent}.values())
    if final is None:
        return RunResult(request.plugin, transport, ids, len(all_ids), {}, list(all_ids), {},
                         messages, 0, False, False, wall, killed=killed, auctions=auctions,
                         detail=result.detail or first.detail)
    routes = {d: r for d, r in routes.items() if d not in killed}
    covered = sorted([w for r in routes.values() for w in r] + list(final.unassigned))
    converged = covered == sorted(all_ids)
    return RunResult(
        plugin=request.plugin, transport=transport, drone_ids=ids, waypoints=len(all_ids),
        routes=routes, unassigned=list(final.unassigned),
        distances_m=route_lengths(routes, request.waypoints, starts), messages=messages,
        rounds=final.rounds, converged=converged, agreed=result.survivors_agree,
        wall_s=wall, auction_id=str(final.auction_id), digest=final.digest, killed=killed,
        excluded=list(final.excluded), auctions=auctions,
        detail="" if converged else "routes do not cover every waypoint exactly once",
    )


async def run_auction_offline(request: RunRequest, transport: Transport = "inproc") -> RunResult:
    """Run `request` over `transport` and measure the allocation."""
    fleet: LabFleet = (InProcLabFleet(request) if transport == "inproc"
                       else ZenohLabFleet(request))
    try:
        return await run_with_fleet(request, fleet, transport)
    finally:
        await fleet.close()
