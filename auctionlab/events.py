"""What a lab fleet reports while an offline auction runs, as typed events, and what every lab
fleet (in-process or one Zenoh process per drone) offers the runner.

The events are msgspec structs tagged by kind, so the Zenoh worker process writes them to
its stdout as JSON lines and the parent reads them back as the same types the in-process
fleet puts on its queue: one orchestration (`auctionlab/runner.py`) serves both transports.
"""

from __future__ import annotations

import asyncio
from collections.abc import Sequence
from typing import Any, Literal, Protocol

import msgspec

from auction.events import AuctionEnded
from auction.model import Assignment, AuctionId, Participant, Waypoint


class LabEvent(msgspec.Struct, frozen=True, kw_only=True, tag_field="e"):
    """Something that happened at `drone` at `t` (its monotonic clock)."""

    drone: str
    t: float = 0.0


class Started(LabEvent, frozen=True, kw_only=True, tag="started"):
    """The drone joined an auction; `sent` is how many messages it has forwarded so far."""

    sent: int


class Converged(LabEvent, frozen=True, kw_only=True, tag="converged"):
    """The drone agreed on an assignment."""

    sent: int
    auction_id: AuctionId
    digest: str
    routes: dict[str, list[str]]
    unassigned: list[str]
    members: list[str]
    excluded: list[str]
    rounds: int

    @classmethod
    def of(cls, drone: str, a: Assignment, t: float, sent: int) -> Converged:
        return cls(drone=drone, t=t, sent=sent, auction_id=a.auction_id, digest=a.digest,
                   routes={k: list(v) for k, v in a.routes.items()},
                   unassigned=list(a.unassigned), members=list(a.members),
                   excluded=list(a.excluded), rounds=a.rounds)

    def assignment(self) -> Assignment:
        return Assignment(
            auction_id=self.auction_id, routes={d: tuple(r) for d, r in self.routes.items()},
            unassigned=tuple(self.unassigned), members=tuple(self.members),
            excluded=tuple(self.excluded), digest=self.digest, rounds=self.rounds, reason="",
        )


class Ended(LabEvent, frozen=True, kw_only=True, tag="ended"):
    """An auction ended at the drone without (further) agreement: superseded or failed."""

    sent: int
    auction: str
    status: Literal["superseded", "failed"]
    detail: str
    successor: bool

    @classmethod
    def of(cls, drone: str, e: AuctionEnded, t: float, sent: int) -> Ended:
        return cls(drone=drone, t=t, sent=sent, auction=str(e.auction_id), status=e.status,
                   detail=e.detail, successor=e.superseded_by is not None)


class PeerChanged(LabEvent, frozen=True, kw_only=True, tag="membership"):
    """The drone saw `peer` join or get lost."""

    kind: Literal["joined", "lost"]
    peer: str


class Exited(LabEvent, frozen=True, kw_only=True, tag="exited"):
    """The drone died (killed as planned, or its process ended with `rc`)."""

    rc: int | None = None


class Failed(LabEvent, frozen=True, kw_only=True, tag="error"):
    """The drone could not start its auction."""

    error: str


class Ready(LabEvent, frozen=True, kw_only=True, tag="ready"):
    """A Zenoh worker is up and sees every other worker."""

    peers: list[str]


class Metrics(LabEvent, frozen=True, kw_only=True, tag="metrics"):
    """A Zenoh worker's counters, sent as it exits."""

    sent: int
    by_type: dict[str, int]
    received: dict[str, int]
    swarmlink: dict[str, Any]


AnyLabEvent = Started | Converged | Ended | PeerChanged | Exited | Failed | Ready | Metrics


class LabFleet(Protocol):
    """N simulated drones running the real Auction Behavior, reporting on `events`."""

    events: asyncio.Queue[AnyLabEvent]

    async def start(self) -> None: ...

    def go(self, drones: Sequence[str], waypoints: Sequence[Waypoint],
           participants: Sequence[Participant], reason: str, epoch: int) -> None: ...

    def alive(self) -> set[str]: ...

    async def finish(self) -> dict[str, int]: ...

    async def close(self) -> None: ...
