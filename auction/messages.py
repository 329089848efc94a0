"""The auction's wire messages (SwarmLink message types) and their semantic checks.

Every message but StartAuction names its auction, the hash of its StartAuction (`spec`), and
the sender's view (`excluded`: participants the sender no longer waits for), so a receiver can
tell a stale, a current and a newer view apart.
"""

from __future__ import annotations

import hashlib
from typing import Annotated, ClassVar

import msgspec

from auction.model import (
    Alt,
    AuctionId,
    DroneId,
    Lat,
    Lon,
    Participant,
    Waypoint,
    WaypointId,
    finite,
)
from auction.registry import DEFAULT_PLUGIN
from auction.sortie_clock import SortieTerms
from swarmlink.messages import Message

MAX_WAYPOINTS = 5000
MAX_PARTICIPANTS = 256
SpecHash = Annotated[str, msgspec.Meta(min_length=16, max_length=16, pattern="^[0-9a-f]+$")]
Round = Annotated[int, msgspec.Meta(ge=0, le=1_000_000)]
Excluded = Annotated[list[DroneId], msgspec.Meta(max_length=MAX_PARTICIPANTS)]
Name = Annotated[str, msgspec.Meta(min_length=1, max_length=32)]


def _check_excluded(excluded: list[str]) -> None:
    if len(set(excluded)) != len(excluded):
        raise ValueError("excluded lists a drone twice")


class StartAuction(Message, frozen=True, kw_only=True):
    """Opens an auction: everything a bidder needs, so bidders set up inside its callback.

    `origin` is the geodetic origin of the ENU frame every bidder computes distances in;
    `attempt` counts re-auctions of one allocation after a digest mismatch. `waypoints` is the
    work, points and passes: at most MAX_WAYPOINTS, whose largest StartAuction (64-character
    ids, all passes, 20 drones) is 612 kB, within SwarmLink's default payload of 1 MiB.
    """

    TYPE: ClassVar[str] = "auction.start"
    VERSION: ClassVar[int] = 1

    auction: AuctionId
    attempt: Annotated[int, msgspec.Meta(ge=0, le=100)] = 0
    reason: Annotated[str, msgspec.Meta(max_length=64)] = ""
    plugin: Name = DEFAULT_PLUGIN
    cost: Name = "euclidean"
    origin: tuple[Lat, Lon, Alt]
    waypoints: Annotated[list[Waypoint], msgspec.Meta(max_length=MAX_WAYPOINTS)]
    participants: Annotated[
        list[Participant], msgspec.Meta(min_length=1, max_length=MAX_PARTICIPANTS)
    ]
    sorties: SortieTerms | None = None

    def check(self) -> None:
        ids = [w.id for w in self.waypoints]
        if len(set(ids)) != len(ids):
            dup = next(i for i in ids if ids.count(i) > 1)
            raise ValueError(f"waypoint id {dup!r} appears twice")
        drones = [p.id for p in self.participants]
        if len(set(drones)) != len(drones):
            dup = next(d for d in drones if drones.count(d) > 1)
            raise ValueError(f"participant {dup!r} appears twice")
        if not finite(*self.origin):
            raise ValueError("origin is not finite")
        if self.sorties is not None:
            self.sorties.check()

    def spec_hash(self) -> str:
        """Short hash of this exact spec; later messages carry it to catch two specs, one id.

        Points are hashed in their four-field form (without the trailing nil of the absent
        `end`), so a point auction hashes as it did before passes existed and drones of
        either version agree on it; a drone that predates passes drops a pass's end when it
        decodes it, so it hashes a pass auction differently and cannot join it."""
        fields = {f: getattr(self, f) for f in self.__struct_fields__}
        fields["waypoints"] = [w if w.end is not None else (w.id, w.lat, w.lon, w.alt_m)
                               for w in self.waypoints]
        if self.sorties is None:  # an auction without sorties hashes as it did before them
            del fields["sorties"]
        return hashlib.sha256(msgspec.msgpack.encode(fields)).hexdigest()[:16]


class Bid(Message, frozen=True, kw_only=True):
    """`bidder`'s bid in `round` of the view `excluded`: a waypoint and its cost, or a decline
    (waypoint None). `extra` is plugin-defined. A peer may relay another member's bid."""

    TYPE: ClassVar[str] = "auction.bid"
    VERSION: ClassVar[int] = 1

    auction: AuctionId
    spec: SpecHash
    excluded: Excluded
    round: Round
    bidder: DroneId
    waypoint: WaypointId | None
    cost: Annotated[float, msgspec.Meta(ge=0.0)] | None
    extra: Annotated[bytes, msgspec.Meta(max_length=16384)] = b""

    def check(self) -> None:
        _check_excluded(self.excluded)
        if (self.waypoint is None) != (self.cost is None):
            raise ValueError("a bid names both a waypoint and a cost, or neither")
        if self.cost is not None and not finite(self.cost):
            raise ValueError("bid cost is not finite")


class AuctionDigest(Message, frozen=True, kw_only=True):
    """`member` finished the view `excluded` after `rounds` rounds with assignment `digest`."""

    TYPE: ClassVar[str] = "auction.digest"
    VERSION: ClassVar[int] = 1

    auction: AuctionId
    spec: SpecHash
    excluded: Excluded
    member: DroneId
    rounds: Round
    digest: Annotated[str, msgspec.Meta(min_length=64, max_length=64, pattern="^[0-9a-f]+$")]

    def check(self) -> None:
        _check_excluded(self.excluded)


class AuctionQuery(Message, frozen=True, kw_only=True):
    """A stalled node asks: send me what you hold from `missing` for `round` (their digests when
    `digests`), and the StartAuction itself when `want_spec` (then `spec` is empty)."""

    TYPE: ClassVar[str] = "auction.query"
    VERSION: ClassVar[int] = 1

    auction: AuctionId
    spec: Annotated[str, msgspec.Meta(max_length=16)] = ""
    excluded: Excluded = msgspec.field(default_factory=list)
    round: Round = 0
    missing: Excluded = msgspec.field(default_factory=list)
    digests: bool = False
    want_spec: bool = False

    def check(self) -> None:
        _check_excluded(self.excluded)
        if not self.want_spec and len(self.spec) != 16:
            raise ValueError("a query that does not ask for the spec must name it")


AuctionMessage = StartAuction | Bid | AuctionDigest | AuctionQuery
MESSAGE_TYPES: tuple[type[Message], ...] = (StartAuction, Bid, AuctionDigest, AuctionQuery)
