"""Values the auction speaks in: waypoints, participants, auction ids and assignments."""

from __future__ import annotations

import functools
import math
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Annotated

import msgspec

DroneId = Annotated[str, msgspec.Meta(min_length=1, max_length=64)]
WaypointId = Annotated[str, msgspec.Meta(min_length=1, max_length=64)]
Lat = Annotated[float, msgspec.Meta(ge=-90.0, le=90.0)]
Lon = Annotated[float, msgspec.Meta(ge=-180.0, le=180.0)]
Alt = Annotated[float, msgspec.Meta(ge=-1000.0, le=20000.0)]
Percent = Annotated[float, msgspec.Meta(ge=0.0, le=100.0)]

_NUMBER_RUN = re.compile(r"(\d+)")


@functools.lru_cache(maxsize=4096)
def drone_order_key(drone_id: str) -> tuple[tuple[int, int, str], ...]:
    """Total order on drone ids, numbers compared as numbers ("d2" before "d10").

    Every tie and priority rule of the auction ("lower drone id wins") uses this key.
    """
    parts = tuple(
        (0, int(p), "") if p.isdigit() else (1, 0, p) for p in _NUMBER_RUN.split(drone_id) if p
    )
    return (*parts, (-1, 0, drone_id))


def sort_drones(drone_ids: Iterable[str]) -> tuple[str, ...]:
    return tuple(sorted(drone_ids, key=drone_order_key))


class Waypoint(msgspec.Struct, frozen=True, array_like=True):
    """A unit of work, geodetic WGS84 (alt_m: metres above the ellipsoid): a point to inspect,
    or, with an `end`, a pass: the straight stretch from this position to `end`, flown in
    either direction (`auction.passes` says which). A point is a pass of length zero.

    On the wire a point is the array [id, lat, lon, alt_m, nil]; drones that predate passes
    read it (they ignore the trailing element) and hash it as they always did
    (`StartAuction.spec_hash`)."""

    id: WaypointId
    lat: Lat
    lon: Lon
    alt_m: Alt = 0.0
    end: tuple[Lat, Lon, Alt] | None = None

    @property
    def end_position(self) -> tuple[float, float, float]:
        """The second end: `end`, or the waypoint's own position for a point."""
        return self.end if self.end is not None else (self.lat, self.lon, self.alt_m)


class Participant(msgspec.Struct, frozen=True, array_like=True):
    """A drone taking part in an auction, as the initiator (or the drone itself) knows it.

    `endurance_s` is flight time at `speed_m_s` on a full battery; `reserve_pct` is the share of
    battery that must be left on return; `home` defaults to the current position.
    `committed_m` is route the drone flies before what it wins here (a re-auction that keeps
    its route and appends to it): it delays the drone's finish, and `battery_pct` should
    already be net of it.
    """

    id: DroneId
    lat: Lat
    lon: Lon
    alt_m: Alt = 0.0
    battery_pct: Percent = 100.0
    speed_m_s: Annotated[float, msgspec.Meta(gt=0.0, le=200.0)] = 8.0
    endurance_s: Annotated[float, msgspec.Meta(gt=0.0, le=1e6)] = 1800.0
    reserve_pct: Percent = 25.0
    home: tuple[Lat, Lon, Alt] | None = None
    committed_m: Annotated[float, msgspec.Meta(ge=0.0, le=1e7)] = 0.0

    @property
    def home_position(self) -> tuple[float, float, float]:
        return self.home if self.home is not None else (self.lat, self.lon, self.alt_m)


class AuctionId(msgspec.Struct, frozen=True, array_like=True):
    """Who started an auction and in which epoch; unique per start.

    `epoch` is a logical clock (one more than the highest epoch the initiator has seen), so
    drones reacting to the same event start the same epoch; `stamp` (the initiator's clock in
    ms) tells apart two starts by one initiator in one epoch, e.g. across a restart.
    """

    epoch: Annotated[int, msgspec.Meta(ge=1, le=2**53)]
    initiator: DroneId
    stamp: Annotated[int, msgspec.Meta(ge=0, le=2**63 - 1)] = 0

    def supersedes(self, other: AuctionId) -> bool:
        """True when this auction takes precedence: newer epoch, then lower initiator, then newer
        stamp."""
        if self.epoch != other.epoch:
            return self.epoch > other.epoch
        if self.initiator != other.initiator:
            return drone_order_key(self.initiator) < drone_order_key(other.initiator)
        return self.stamp > other.stamp

    def __str__(self) -> str:
        return f"{self.epoch}/{self.initiator}/{self.stamp}"


def finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


@dataclass(frozen=True, eq=True)
class Assignment:
    """An agreed allocation: every waypoint of the auction is in exactly one route or in
    `unassigned` (declined by every member, e.g. out of every drone's energy range).

    `members` are the drones the auction allocated over (participants minus `excluded`, the
    ones lost or silent during it). Routes are in visit order. `digest` is what the members
    compared to check they agree.
    """

    auction_id: AuctionId
    routes: Mapping[str, tuple[str, ...]]
    unassigned: tuple[str, ...]
    members: tuple[str, ...]
    excluded: tuple[str, ...]
    digest: str
    rounds: int
    reason: str

    def route(self, drone_id: str) -> tuple[str, ...]:
        return self.routes.get(drone_id, ())

    @property
    def waypoint_ids(self) -> frozenset[str]:
        """Every waypoint the auction covered (assigned or not)."""
        assigned = (w for route in self.routes.values() for w in route)
        return frozenset(assigned).union(self.unassigned)
