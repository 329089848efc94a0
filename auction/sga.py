"""The paper's sequential greedy auction (plugin `sga`) and the same rule computed centrally.

Each round every member bids for its cheapest unclaimed waypoint from its current position
(ties: lower waypoint index); the lowest bid wins (ties: lower drone id); the winner moves
there (for a pass: to the end it leaves it by); rounds go on until every waypoint is claimed,
or every member declines the rest.
One waypoint per round: at most M rounds of N bids, O(N*M) messages.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.typing import NDArray

from auction.costs import CostFunction, DroneState
from auction.model import drone_order_key
from auction.passes import as_ends
from auction.plugin import Allocation, AuctionContext, AuctionPlugin, BidChoice, ReceivedBid


def cheapest(
    cost: CostFunction, state: DroneState, unclaimed: NDArray[np.intp], enu: NDArray[np.float64]
) -> BidChoice:
    """The cheapest finite-cost waypoint among `unclaimed` for `state`, or a decline; `enu`
    holds every waypoint's point (M, 3) or pass ends (M, 2, 3)."""
    if len(unclaimed) == 0:
        return BidChoice.decline()
    costs = cost.costs(state, enu[unclaimed])
    best = int(np.argmin(costs))
    if not np.isfinite(costs[best]):
        return BidChoice.decline()
    return BidChoice(int(unclaimed[best]), float(costs[best]))


class SequentialGreedy(AuctionPlugin):
    """Plugin `sga`: the paper's rule, one claim per round."""

    name = "sga"

    def __init__(self, ctx: AuctionContext) -> None:
        super().__init__(ctx)
        self._claimed = np.zeros(len(ctx.waypoint_ids), dtype=bool)
        self._routes: dict[str, list[int]] = {m: [] for m in ctx.members}
        self._round_bids: list[ReceivedBid] = []
        self._state = ctx.my_state
        self._ends = ctx.ends_enu
        self._declined_all = False

    def compute_bid(self, unclaimed: NDArray[np.intp], my_state: DroneState) -> BidChoice:
        return cheapest(self.ctx.cost, my_state, unclaimed, self._ends)

    def on_bid_received(self, bid: ReceivedBid) -> None:
        self._round_bids.append(bid)
        if len(self._round_bids) == len(self.ctx.members):
            self._close_round()

    def _close_round(self) -> None:
        valid = [
            b for b in self._round_bids
            if b.waypoint is not None and b.cost is not None and not self._claimed[b.waypoint]
        ]
        self._round_bids = []
        if not valid:
            self._declined_all = True
            return
        win = min(valid, key=lambda b: (b.cost, drone_order_key(b.bidder)))
        assert win.waypoint is not None
        self._claimed[win.waypoint] = True
        self._routes[win.bidder].append(win.waypoint)
        if win.bidder == self.ctx.self_id and self._state is not None:
            self._state = self._state.taking(self._ends[win.waypoint])

    def check_convergence(self) -> bool:
        return self._declined_all or bool(self._claimed.all())

    def unclaimed(self) -> NDArray[np.intp]:
        return np.flatnonzero(~self._claimed)

    def my_state(self) -> DroneState:
        if self._state is None:
            raise RuntimeError("an observer has no state to bid from")
        return self._state

    def allocation(self) -> Allocation:
        return Allocation(
            routes={m: tuple(r) for m, r in self._routes.items()},
            unassigned=tuple(int(i) for i in self.unclaimed()),
        )

    def max_rounds(self) -> int:
        return len(self.ctx.waypoint_ids) + 1


def greedy_reference(
    states: Mapping[str, DroneState], enu: NDArray[np.float64], cost: CostFunction
) -> Allocation:
    """The same rule computed in one place: the oracle tests and benchmarks compare against.
    `enu`: every waypoint's point (M, 3) or pass ends (M, 2, 3)."""
    enu = as_ends(enu)
    claimed = np.zeros(len(enu), dtype=bool)
    current = dict(states)
    routes: dict[str, list[int]] = {d: [] for d in states}
    while not claimed.all():
        unclaimed = np.flatnonzero(~claimed)
        bids = [(d, cheapest(cost, s, unclaimed, enu)) for d, s in current.items()]
        valid = [
            (c.cost, drone_order_key(d), d, c.waypoint) for d, c in bids if c.waypoint is not None
        ]
        if not valid:
            break
        _, _, winner, w = min(valid)
        assert w is not None
        claimed[w] = True
        routes[winner].append(w)
        current[winner] = current[winner].taking(enu[w])
    return Allocation(
        routes={d: tuple(r) for d, r in routes.items()},
        unassigned=tuple(int(i) for i in np.flatnonzero(~claimed)),
    )
