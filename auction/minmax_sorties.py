"""The makespan allocator's last step with battery swaps: fewer swaps for the crews.

Balancing flight time gives every drone about as many sorties, so with few crews the fleet
waits in the swap queue (16 drones, 2 crews: 7.6 minutes of flight, 13 of mission). Each
drone with more than one sortie, the longest first, tries to give the items of its last
sortie to others, each where it lengthens the route least (by length, then priced exactly)
without adding a sortie to it; the move is kept when the makespan with the crews' queue
(`Fleet.span`) gets shorter, and the drones are tried again while that happens. Every member
computes it alike from the agreed routes; a budget of priced insertions bounds it on large
plans, and a route whose last sortie has no room for an item is not priced.
"""

from __future__ import annotations

import numpy as np

from auction.exact import Ints
from auction.minmax_fleet import Fleet

RELIEF_BUDGET = 20_000
"""Route items priced in sorties at most, over all insertions tried (every member prices
them all)."""


class _Relief:
    def __init__(self, fleet: Fleet, routes: list[Ints]) -> None:
        assert fleet.clocks is not None
        self.fleet, self.clocks = fleet, fleet.clocks
        self.budget = RELIEF_BUDGET
        self.none = np.zeros(len(routes), dtype=np.int64)
        self.floor = [c.items(np.zeros_like(fleet.own), fleet.own) for c in self.clocks]

    def room(self, j: int, route: Ints) -> int:
        """The most ticks one of member j's sorties could still fly (a battery's, for an
        idle member)."""
        clock, sorties = self.clocks[j], self.fleet.sorties(j, route)
        if not sorties:
            return clock.full
        first = clock.budget(self.fleet.drones[j].battery_pct)
        return max((first if i == 0 else clock.full) - ticks
                   for i, (ticks, _) in enumerate(sorties))

    def give_last_sortie(self, routes: list[Ints], k: int) -> tuple[int, list[Ints]] | None:
        """(the makespan, the routes) with member k's last sortie given away; None if it has
        one sortie, or an item finds no place."""
        sorties = self.fleet.sorties(k, routes[k])
        last = sorties[-1][1] if len(sorties) > 1 else 0
        if not last:
            return None
        trial = list(routes)
        trial[k] = routes[k][:-last]
        for w in (int(x) for x in routes[k][-last:]):
            placed = self.cheapest(trial, k, w)
            if placed is None:
                return None
            trial[placed[0]] = placed[1]
        return self.fleet.span(trial, self.none), trial

    def cheapest(self, routes: list[Ints], giver: int, w: int) -> tuple[int, Ints] | None:
        """The member (not `giver`) whose route takes item `w` at its shortest insertion
        with the least time and no sortie more (an idle member flies it as its one sortie),
        and that route; None if nobody can."""
        fleet = self.fleet
        best: tuple[int, int, Ints] | None = None
        for j, r in enumerate(routes):
            if j == giver or self.budget <= 0 or self.floor[j][w] > self.room(j, r):
                continue
            self.budget -= len(r) + 1
            at = np.arange(len(r) + 1, dtype=np.int64)
            length, _ = fleet.view(j, r).insertions(at, np.full(len(at), w, dtype=np.int64))
            route = np.insert(r, int(np.argmin(length)), w)
            if len(fleet.sorties(j, route)) > max(1, len(fleet.sorties(j, r))):
                continue
            key = fleet.route_ticks(j, route)
            if best is None or (key, j) < (best[0], best[1]):
                best = (key, j, route)
        return None if best is None else (best[1], best[2])


def relieve_swaps(fleet: Fleet, routes: list[Ints]) -> list[Ints]:
    """`routes` with the swaps the crews need cut down where that ends the mission sooner
    (see the module docstring); as given without sorties."""
    n = len(routes)
    if fleet.clocks is None or n < 2:
        return routes
    relief = _Relief(fleet, routes)
    routes = list(routes)
    best = fleet.span(routes, relief.none)
    improved = True
    while improved and relief.budget > 0:
        improved = False
        for k in sorted(range(n), key=lambda k: (-fleet.route_ticks(k, routes[k]), k)):
            got = relief.give_last_sortie(routes, k)
            if got is not None and got[0] < best:
                best, routes, improved = got[0], got[1], True
    return routes
