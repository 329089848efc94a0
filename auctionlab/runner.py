"""Offline auction runs: N simulated participants run the real Auction Behavior, in-process or as
Zenoh processes on loopback, optionally with kills, and the allocation is measured.

`run_auction_offline(request, transport)` is what `pvswarm auction run` and the benchmark
call. A fleet (in-process or Zenoh) reports events as plain dicts (the worker process's
stdout protocol), so one orchestration serves both transports. A drone killed after its
fleet agreed leaves routes to nobody: then the survivors re-auction them as the agent would
(scope policy), and the result combines both auctions.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol

import msgspec

from auction.events import AuctionEnded
from auction.geo import LocalFrame, path_length
from auction.model import Assignment, AuctionId, Participant, Waypoint, sort_drones
from auction.registry import DEFAULT_COST, DEFAULT_PLUGIN
from auction.run import CoreConfig
from auction.scope import Scope, merge_routes, plan_reauction

Event = dict[str, Any]
Transport = Literal["inproc", "zenoh"]
KillAt = int | Literal["start", "digest", "agreed"]
KILL_MOMENTS = ("start", "digest", "agreed")


@dataclass(frozen=True)
class RunRequest:
    """One offline auction. `kills` maps a drone to when it dies: a round number (on receiving
    a bid of that round), "start" (as it joins the auction: an initiator right after sending
    its StartAuction), "digest" (on receiving the first digest: agreement under way) or
    "agreed" (right after it agreed)."""

    waypoints: tuple[Waypoint, ...]
    drones: tuple[Participant, ...]
    plugin: str = DEFAULT_PLUGIN
    cost: str = DEFAULT_COST
    starters: tuple[str, ...] = ()
    kills: tuple[tuple[str, KillAt], ...] = ()
    scope: Scope = "orphaned"
    core: CoreConfig = field(default_factory=CoreConfig)
    timeout_s: float = 120.0
    lease_ms: int = 1000

    @property
    def first_starters(self) -> tuple[str, ...]:
        return self.starters or (sort_drones(d.id for d in self.drones)[0],)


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
    """Each route's length from its drone's start through its waypoints, no return (metres)."""
    by_id = {w.id: w for w in waypoints}
    lat0 = min([w.lat for w in waypoints] + [s.lat for s in starts.values()])
    lon0 = min([w.lon for w in waypoints] + [s.lon for s in starts.values()])
    frame = LocalFrame(lat0, lon0, 0.0)
    out = {}
    for drone, route in routes.items():
        s = starts[drone]
        stops = [by_id[w] for w in route]
        pts = frame.to_enu([s.lat] + [w.lat for w in stops], [s.lon] + [w.lon for w in stops],
                           [s.alt_m] + [w.alt_m for w in stops])
        out[drone] = path_length(pts)
    return out


def assignment_event(drone: str, a: Assignment, t: float, sent: int) -> Event:
    aid = a.auction_id
    return {
        "e": "converged", "d": drone, "t": t, "epoch": aid.epoch, "initiator": aid.initiator,
        "stamp": aid.stamp, "auction": str(aid), "digest": a.digest,
        "routes": {k: list(v) for k, v in a.routes.items()}, "unassigned": list(a.unassigned),
        "members": list(a.members), "excluded": list(a.excluded), "rounds": a.rounds,
        "sent": sent,
    }


def ended_event(drone: str, e: AuctionEnded, t: float, sent: int) -> Event:
    return {"e": "ended", "d": drone, "t": t, "auction": str(e.auction_id), "status": e.status,
            "detail": e.detail, "successor": e.superseded_by is not None, "sent": sent}


class Fleet(Protocol):
    events: asyncio.Queue[Event]

    async def start(self) -> None: ...

    def go(self, drones: Sequence[str], waypoints: Sequence[Waypoint],
           participants: Sequence[Participant], reason: str, epoch: int) -> None: ...

    def alive(self) -> set[str]: ...

    async def finish(self) -> dict[str, int]: ...

    async def close(self) -> None: ...


@dataclass
class _Agreement:
    final: Event | None
    survivors_agree: bool
    done_at: float
    detail: str = ""
    sent: dict[str, int] = field(default_factory=dict)


def _auction_id(ev: Event) -> AuctionId:
    return AuctionId(ev["epoch"], ev["initiator"], ev["stamp"])


NOBODY_STARTED = "every starter died before any drone heard of its auction"


async def _await_agreement(fleet: Fleet, deadline: float, after: Event | None, *,
                           starters: Sequence[str] = (),
                           quiet_s: float = 0.3, orphan_grace_s: float = 2.0) -> _Agreement:
    """Consume events until every surviving drone holds the same latest assignment of a newer
    auction than `after`, knows of every death, and nothing changed for `quiet_s`; or, when
    every one of `starters` died and no survivor joined an auction for `orphan_grace_s`,
    report NOBODY_STARTED."""
    started: set[str] = set()
    latest: dict[str, Event] = {}
    failed: dict[str, str] = {}
    lost: dict[str, set[str]] = {}
    dead: set[str] = set()
    sent: dict[str, int] = {}
    last_change = time.monotonic()
    while True:
        alive = fleet.alive()
        finals = [latest.get(d) for d in alive]
        settled = all(f is not None for f in finals) and len(
            {(f["auction"], f["digest"]) for f in finals if f is not None}) == 1
        heard = all(dead <= lost.get(d, set()) | {d} for d in alive)
        if settled and heard and time.monotonic() - last_change >= quiet_s:
            final = finals[0]
            assert final is not None
            done = max(f["t"] for f in finals if f is not None)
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
        who = ev.get("d", "")
        if "sent" in ev:
            sent[who] = ev["sent"]
        kind = ev["e"]
        if kind == "started":
            started.add(who)
        if kind == "converged" and (
                after is None or _auction_id(ev).supersedes(_auction_id(after))):
            latest[who] = ev
            failed.pop(who, None)
        elif kind == "ended" and ev["status"] == "failed" and not ev["successor"]:
            failed[who] = ev["detail"]
        elif kind == "lost":
            lost.setdefault(who, set()).add(ev["peer"])
        elif kind == "exited":
            dead.add(who)


async def run_with_fleet(request: RunRequest, fleet: Fleet, transport: str) -> RunResult:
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
        routes = {d: list(r) for d, r in final["routes"].items()}
        dead = set(ids) - fleet.alive()
        orphaned = sorted(d for d in dead if routes.get(d))
        if orphaned:
            survivors = [starts[d] for d in ids if d in fleet.alive()]
            plan = plan_reauction(request.scope, request.waypoints, routes, survivors, orphaned)
            fleet.go([d.id for d in survivors], plan.waypoints, plan.participants, "peer-lost",
                     final["epoch"] + 1)
            result = await _await_agreement(fleet, deadline, final)
            auctions += 1
            if result.final is not None:
                follow = result.final
                merged = merge_routes(request.scope, routes, _as_assignment(follow), orphaned)
                routes = {d: list(r) for d, r in merged.items()}
                final = {**final, "rounds": final["rounds"] + follow["rounds"],
                         "auction": follow["auction"], "digest": follow["digest"],
                         "unassigned": follow["unassigned"]}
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
    covered = sorted([w for r in routes.values() for w in r] + list(final["unassigned"]))
    converged = covered == sorted(all_ids)
    return RunResult(
        plugin=request.plugin, transport=transport, drone_ids=ids, waypoints=len(all_ids),
        routes=routes, unassigned=list(final["unassigned"]),
        distances_m=route_lengths(routes, request.waypoints, starts), messages=messages,
        rounds=final["rounds"], converged=converged, agreed=result.survivors_agree,
        wall_s=wall, auction_id=final["auction"], digest=final["digest"], killed=killed,
        excluded=list(final["excluded"]), auctions=auctions,
        detail="" if converged else "routes do not cover every waypoint exactly once",
    )


def _as_assignment(ev: Event) -> Assignment:
    return Assignment(
        auction_id=_auction_id(ev),
        routes={d: tuple(r) for d, r in ev["routes"].items()},
        unassigned=tuple(ev["unassigned"]), members=tuple(ev["members"]),
        excluded=tuple(ev["excluded"]), digest=ev["digest"], rounds=ev["rounds"], reason="",
    )


async def run_auction_offline(request: RunRequest, transport: Transport = "inproc") -> RunResult:
    """Run `request` over `transport` and measure the allocation."""
    fleet: Fleet
    if transport == "inproc":
        from auctionlab.inproc import InProcFleet

        fleet = InProcFleet(request)
    else:
        from auctionlab.zenoh_fleet import ZenohFleet

        fleet = ZenohFleet(request)
    try:
        return await run_with_fleet(request, fleet, transport)
    finally:
        await fleet.close()


def fleet_at(launch: tuple[float, float], n: int, **state: Any) -> tuple[Participant, ...]:
    """`n` drones d1..dn at `launch` (state: battery_pct, speed_m_s, ... for every drone)."""
    return tuple(msgspec.structs.replace(Participant(f"d{i + 1}", launch[0], launch[1]), **state)
                 for i in range(n))


def fleet_spread(waypoints: Sequence[Waypoint], n: int, **state: Any) -> tuple[Participant, ...]:
    """`n` drones d1..dn on the ground spread over the plant: drone i below waypoint i*M/n
    (as drones already out at a re-auction would be)."""
    if not waypoints:
        raise ValueError("no waypoints to spread the drones over")
    m = len(waypoints)
    return tuple(msgspec.structs.replace(
        Participant(f"d{i + 1}", waypoints[i * m // n].lat, waypoints[i * m // n].lon), **state)
        for i in range(n))
