"""Inputs to and outputs of the sans-IO auction core. Every input carries `now` (seconds on
the caller's monotonic clock): the core has no clock of its own."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

from auction.messages import AuctionMessage
from auction.model import Assignment, AuctionId, Participant, Waypoint
from auction.registry import DEFAULT_COST, DEFAULT_PLUGIN
from auction.sortie_clock import SortieTerms

# ---- inputs -------------------------------------------------------------------------------


@dataclass(frozen=True)
class StartLocal:
    """This drone starts an auction (initial allocation or re-auction).

    `origin` defaults to the south-west corner of all points; `stamp` should be the wall clock
    in ms (it only tells apart two starts of this drone in one epoch). `epoch` defaults to one
    more than the newest this drone has seen; drones reacting to one event should pass the
    same epoch (last agreed epoch + 1) so their starts collapse into the lower initiator's
    even when one of them hears of the other's first.
    """

    now: float
    waypoints: Sequence[Waypoint]
    participants: Sequence[Participant]
    reason: str = ""
    plugin: str = DEFAULT_PLUGIN
    cost: str = DEFAULT_COST
    origin: tuple[float, float, float] | None = None
    stamp: int = 0
    epoch: int | None = None
    sorties: SortieTerms | None = None


@dataclass(frozen=True)
class Received:
    """A decoded, validated message from peer `sender`. `my_state` is this drone's own current
    state; it is used if the message is a StartAuction this drone takes part in."""

    now: float
    message: AuctionMessage
    sender: str
    my_state: Participant | None = None


@dataclass(frozen=True)
class PeerJoined:
    now: float
    peer: str


@dataclass(frozen=True)
class PeerLost:
    now: float
    peer: str


@dataclass(frozen=True)
class Tick:
    """Time has passed; call at `AuctionCore.next_deadline()` at the latest."""

    now: float


@dataclass(frozen=True)
class Abort:
    """Give up the current auction here (e.g. its StartAuction could not be sent)."""

    now: float
    detail: str


CoreInput = StartLocal | Received | PeerJoined | PeerLost | Tick | Abort

# ---- outputs ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Send:
    """Forward `message`; `to` None = every reachable peer."""

    message: AuctionMessage
    to: frozenset[str] | None = None


@dataclass(frozen=True)
class AuctionStarted:
    """This drone joined an auction (its own or a peer's)."""

    auction_id: AuctionId
    reason: str
    waypoint_ids: tuple[str, ...]
    participants: tuple[str, ...]
    plugin: str


@dataclass(frozen=True)
class AuctionConverged:
    """The members agreed (digests checked) on `assignment`. A later AuctionConverged for the
    same auction with more `excluded` drones revises it (a member was lost meanwhile)."""

    assignment: Assignment


@dataclass(frozen=True)
class AuctionEnded:
    """An auction ended without (further) agreement here: superseded by a newer auction, or
    failed (timeout, no members left, persistent disagreement)."""

    auction_id: AuctionId
    status: Literal["superseded", "failed"]
    detail: str
    superseded_by: AuctionId | None = None


CoreOutput = Send | AuctionStarted | AuctionConverged | AuctionEnded
