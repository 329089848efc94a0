"""The AuctionPlugin interface (the paper's Fig. 3): the bidding strategy, separate from the
protocol that carries bids.

The core runs an auction as lock-step rounds over one view (a fixed member set). In each
round it asks every member's plugin for one bid through `compute_bid(unclaimed, my_state)`,
broadcasts it, and once it holds the round's bids from all members it hands them to
`on_bid_received(bid)` one by one in member order (`AuctionContext.members`), then asks
`check_convergence()`. When that is true it takes `allocation()`.

The contract that makes every node end with the same allocation: a plugin's state may depend
only on its context (not `my_state`) and on the bids delivered, and it must be deterministic.
`my_state` (this drone's own, possibly fresher, state) may shape only this drone's own bids.
Any deterministic round-based allocator fits: the paper's sequential greedy auction (`sga`), a
min-max or bundle auction, rounds of route exchange; `extra` carries plugin-defined bid data.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from auction.costs import CostFunction, DroneState
from auction.model import AuctionId
from auction.passes import stack_ends
from auction.sortie_clock import SortieTerms


@dataclass(frozen=True)
class AuctionContext:
    """What a plugin knows of one auction view. `waypoints_enu[i]` is `waypoint_ids[i]` in
    ENU metres and `pass_ends_enu[i]` its pass's other end (None: every waypoint is a point);
    `states` holds every member's state from the StartAuction."""

    auction_id: AuctionId
    self_id: str
    members: tuple[str, ...]
    waypoint_ids: tuple[str, ...]
    waypoints_enu: NDArray[np.float64]
    states: Mapping[str, DroneState]
    my_state: DroneState | None
    cost: CostFunction
    pass_ends_enu: NDArray[np.float64] | None = None
    sorties: SortieTerms | None = None

    @property
    def is_member(self) -> bool:
        return self.my_state is not None

    @property
    def ends_enu(self) -> NDArray[np.float64]:
        """Rows of (first end, second end), ENU metres: both ends alike for a point."""
        return stack_ends(self.waypoints_enu, self.pass_ends_enu)


@dataclass(frozen=True)
class BidChoice:
    """What compute_bid decided: a waypoint index with its cost, or a decline (None, None)."""

    waypoint: int | None
    cost: float | None
    extra: bytes = b""

    @classmethod
    def decline(cls) -> BidChoice:
        return cls(None, None)

    def is_valid(self, waypoints: int) -> bool:
        """A real bid: an index among `waypoints` with a finite, non-negative cost (anything
        else is sent and treated as a decline)."""
        return (self.waypoint is not None and self.cost is not None
                and 0 <= self.waypoint < waypoints
                and math.isfinite(self.cost) and self.cost >= 0)


@dataclass(frozen=True)
class ReceivedBid:
    """A member's bid as delivered to on_bid_received; `waypoint` is an index or None."""

    bidder: str
    round: int
    waypoint: int | None
    cost: float | None
    extra: bytes = b""


@dataclass(frozen=True)
class Allocation:
    """A plugin's result: ordered routes (waypoint indices) per member, and the indices no
    member took."""

    routes: Mapping[str, tuple[int, ...]]
    unassigned: tuple[int, ...]


class AuctionPlugin(ABC):
    """A bidding strategy for one auction view at one node (a new instance per view)."""

    name: ClassVar[str]

    def __init__(self, ctx: AuctionContext) -> None:
        self.ctx = ctx

    @abstractmethod
    def compute_bid(self, unclaimed: NDArray[np.intp], my_state: DroneState) -> BidChoice:
        """This drone's bid for the coming round, given the unclaimed waypoint indices."""

    @abstractmethod
    def on_bid_received(self, bid: ReceivedBid) -> None:
        """Take in one member's bid of the current round (own bid included)."""

    @abstractmethod
    def check_convergence(self) -> bool:
        """True when the allocation is final."""

    @abstractmethod
    def unclaimed(self) -> NDArray[np.intp]:
        """Indices of the waypoints not yet claimed, ascending."""

    @abstractmethod
    def my_state(self) -> DroneState:
        """This drone's current state (after what it has won so far); members only."""

    @abstractmethod
    def allocation(self) -> Allocation:
        """The result, once check_convergence() is true."""

    @abstractmethod
    def max_rounds(self) -> int:
        """An upper bound on rounds; the core fails an auction that exceeds it."""

    def next_bid(self) -> BidChoice:
        """The Fig. 3 step `compute_bid(W, p)` on the plugin's own unclaimed set and state."""
        return self.compute_bid(self.unclaimed(), self.my_state())


PluginFactory = Callable[[AuctionContext], AuctionPlugin]
PluginRegistry = Mapping[str, PluginFactory]
CostRegistry = Mapping[str, CostFunction]
