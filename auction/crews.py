"""The ground crews' swap queue, sans-IO: K people at each launch site swap batteries, a swap
takes S, and a site's crews serve the drones that land there, first landed first served, each
swap by the crew free soonest (ties: the lower crew).

The one queue of the product: the auction prices the makespan with it
(`auction.sortie_clock.SortieClock.mission_ticks`, in integer ticks), the forecast times the
swaps with it (`agent.sorties.schedule`, in seconds) and the simulated crews serve the landed
drones with it (`fleetsim.crews`, in the mission's simulated seconds).

Which drones share a site's crews: where the plan's launch sites are known (the forecast, the
sim), the site each drone is assigned to; in the auction, which knows only where each member
says its home is, the drones whose homes lie together (`sites_of_homes`): a site's pads are a
few metres apart, its crews walk between them, and two sites are farther apart than that.
"""

from __future__ import annotations

import heapq
from collections.abc import Hashable, Iterable
from typing import Generic, TypeVar

import numpy as np

from auction.exact import CM_PER_M, Ints, distances

SITE_RADIUS_M = 50.0
"""Homes within this of each other (directly or through other homes) are at one site: its
crews swap all of them. A drone standing farther than this from its site is at another one."""

N = TypeVar("N", int, float)
S = TypeVar("S", bound=Hashable)


class CrewPool(Generic[N]):
    """One site's `crews` people (at least one), all free at `start`."""

    def __init__(self, crews: int, start: N) -> None:
        self._free: list[tuple[N, int]] = [(start, k) for k in range(max(1, crews))]

    @property
    def free_at(self) -> N:
        """When the crew free soonest is free."""
        return self._free[0][0]

    def serve(self, landed_at: N, swap: N) -> tuple[N, int]:
        """The swap of a drone landed at `landed_at` (call in the order the drones are
        served): when it begins (it is done `swap` later) and which crew does it."""
        free, crew = heapq.heappop(self._free)
        begins = max(free, landed_at)
        heapq.heappush(self._free, (begins + swap, crew))
        return begins, crew


def crews_at_sites(crews: int, start: N, sites: Iterable[S]) -> dict[S, CrewPool[N]]:
    """`crews` people at each of `sites`, all free at `start`."""
    return {site: CrewPool(crews, start) for site in sites}


def sites_of_homes(homes_cm: Ints, radius_m: float = SITE_RADIUS_M) -> list[int]:
    """Each member's site from the homes (N, 3, cm) the members state: homes within
    `radius_m` of each other, directly or through other homes, share a site, named by its
    first member's index. Integer arithmetic: every member groups alike."""
    homes = np.asarray(homes_cm, dtype=np.int64).reshape(-1, 3)
    near = distances(homes[:, None, :], homes[None, :, :]) <= round(radius_m * CM_PER_M)
    site = list(range(len(homes)))
    for k in range(len(homes)):  # each home joins the site of the first home it reaches
        reached = [site[j] for j in np.flatnonzero(near[k]) if j < k]
        if reached:
            low = min(reached)
            merged = {low, *reached}
            site = [low if s in merged else s for s in site]
            site[k] = low
    return site
