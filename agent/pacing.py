"""How soon a drone may ask for another auction: sans-IO, `now` comes with every call.

The first auction a drone asks for after a quiet spell goes at once; each further one waits
for a spacing that doubles from `first_s` up to `max_s`; `quiet_s` without an auction resets
it. Triggers that arrive while a drone waits are judged together when the wait ends, so a
burst of events costs one auction, and what was settled meanwhile (by a peer's auction)
costs none.

Why: every auction re-plans the routes of every drone in flight, costs each member a round
of bids per view and adds a record to the knowledge base that every drone's anti-entropy
carries. A 20-drone fleet on a starved CPU (members silent past the round timeout, peers
lost and found) began 50-200 auctions a minute and flew little. With the defaults a burst
gets at most 6 auctions in its first minute and 2 a minute after; a lone event (a drone
lost, a capture rejected) is not delayed.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

from auction.model import sort_drones

STAGGER_S = 0.25  # the n-th drone by id judges an event this much later than the first ...
STAGGER_MAX_S = 5.0  # ... up to this


def stagger_s(drone_id: str, peers: Iterable[str], step_s: float = STAGGER_S,
              max_s: float = STAGGER_MAX_S) -> float:
    """How much later than the lowest drone this one judges an event all of them see (a
    mission arriving, a peer lost): its rank by id among itself and its reachable peers
    times `step_s`, at most `max_s`. The lowest one usually starts the auction and the others
    find it under way and join it, instead of all N starting one of their own at once (N
    StartAuctions, each adopted and bid on by every drone it reaches before the winner: a
    storm that starved a 20-drone fleet sharing two cores)."""
    order = sort_drones({drone_id, *peers})
    return min(order.index(drone_id) * step_s, max_s)


@dataclass
class AuctionPacer:
    """The spacing between the auctions one drone asks for (seconds on its clock)."""

    first_s: float = 2.0
    max_s: float = 30.0
    quiet_s: float = 60.0
    _last: float | None = field(default=None, init=False)
    _spacing: float = field(default=0.0, init=False)

    def wait_s(self, now: float) -> float:
        """How long from `now` before the next auction may be asked for (0: at once)."""
        if self._last is None or now - self._last >= self.quiet_s:
            return 0.0
        return max(0.0, self._last + self._spacing - now)

    def started(self, now: float) -> None:
        """This drone asked for an auction at `now`."""
        if self._last is None or now - self._last >= self.quiet_s:
            self._spacing = self.first_s
        else:
            self._spacing = min(self._spacing * 2, self.max_s)
        self._last = now
