"""Who works on which routes in an exchange round of the makespan allocator, derived by every
member alike from the agreed routes; and the final hand-out of work to idle drones.

Longest route first, each route is paired with the unpaired route that would still finish
earliest after flying over to it (its time plus the gap between the two routes), provided that
is before the longer route finishes: only then can an exchange shorten the longer one. The
pair's lower member does the work. A pair that failed to improve is skipped until one of its
routes changes; a route nobody pairs is polished by its own drone if it changed since.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from auction.exact import Ints, distances, rounded_root, squared
from auction.minmax_fleet import Fleet

SAMPLE_BUDGET = 600  # route sample points for the gap estimate, over the whole fleet


class PlanHistory:
    """Each route's version, whether it was polished since it last changed, and the work
    (pairs, solo polishes) that failed at the versions the routes then had."""

    def __init__(self, n: int) -> None:
        self.version = [0] * n
        self.polished = [False] * n
        self._failed: dict[tuple[int, ...], tuple[int, ...]] = {}

    def changed(self, members: Iterable[int], *, polished: bool) -> None:
        for k in members:
            self.version[k] += 1
            self.polished[k] = polished

    def failed(self, work: tuple[int, ...]) -> None:
        self._failed[work] = tuple(self.version[k] for k in work)
        if len(work) == 1:
            self.polished[work[0]] = True

    def has_failed(self, work: tuple[int, ...]) -> bool:
        return self._failed.get(work) == tuple(self.version[k] for k in work)


@dataclass(frozen=True)
class Plan:
    """This round's work: disjoint pairs (lower member first) and solo polishes."""

    pairs: tuple[tuple[int, int], ...]
    solo: tuple[int, ...]

    @property
    def empty(self) -> bool:
        return not self.pairs and not self.solo

    def work_of(self, k: int) -> tuple[int, ...] | None:
        """The routes member k proposes for this round, or None (it only observes)."""
        for pair in self.pairs:
            if pair[0] == k:
                return pair
        return (k,) if k in self.solo else None


def route_gaps(fleet: Fleet, routes: Sequence[Ints]) -> Ints:
    """Estimated distance (cm) between every two routes: the closest pair of sample points
    (the drone's start and up to a dozen waypoints spread along its route)."""
    n = len(routes)
    per = int(np.clip(SAMPLE_BUDGET // max(n, 1), 2, 12))
    pts, offsets, at = [], [], 0
    for k, r in enumerate(routes):
        chosen = r[(np.arange(per - 1) * (len(r) - 1)) // max(per - 2, 1)] if len(r) else r
        block = np.vstack([np.asarray(fleet.drones[k].start, dtype=np.int64)[None, :],
                           fleet.points[np.unique(chosen)]])
        pts.append(block)
        offsets.append(at)
        at += len(block)
    allpts = np.vstack(pts)
    sq = squared(allpts[:, None, :], allpts[None, :, :])
    idx = np.asarray(offsets, dtype=np.intp)
    return rounded_root(np.minimum.reduceat(np.minimum.reduceat(sq, idx, axis=0), idx, axis=1))


def plan_round(fleet: Fleet, routes: Sequence[Ints], lengths: Ints,
               history: PlanHistory) -> Plan:
    """This round's plan from the agreed `routes` and their `lengths` (cm)."""
    n = len(routes)
    gaps = route_gaps(fleet, routes) if n > 1 else np.zeros((n, n), dtype=np.int64)
    if fleet.clocks is None:
        ticks = fleet.ticks(lengths)
        reach_all = fleet.ticks(lengths[None, :] + gaps)  # [a, b]: b's time if it flew to a
    else:  # the sorties' times, and the flight over at the speed stated
        ticks = fleet.times(routes, lengths)
        reach_all = ticks[None, :] + fleet.ticks(gaps) - fleet.ticks(np.zeros_like(gaps))
    paired = np.zeros(n, dtype=bool)
    pairs: list[tuple[int, int]] = []
    for a in sorted(range(n), key=lambda k: (-int(ticks[k]), k)):
        if paired[a] or not len(routes[a]):
            continue
        reach = reach_all[a]
        best: tuple[int, int] | None = None
        for b in (int(x) for x in np.flatnonzero(~paired & (reach < ticks[a]))):
            if b == a or history.has_failed((min(a, b), max(a, b))):
                continue
            if best is None or (int(reach[b]), b) < best:
                best = (int(reach[b]), b)
        if best is not None:
            paired[a] = paired[best[1]] = True
            pairs.append((min(a, best[1]), max(a, best[1])))
    solo = tuple(k for k in range(n) if not paired[k] and not history.polished[k]
                 and len(routes[k]) >= 2 and not history.has_failed((k,)))
    return Plan(tuple(pairs), solo)


def settle_idle(fleet: Fleet, routes: list[Ints], lengths: Ints) -> list[Ints]:
    """Give each idle drone (member order) the single waypoint from a route of two or more
    whose move keeps (makespan, total) lowest, if the makespan does not grow and both drones
    still get home with their reserve."""
    routes, lengths = list(routes), np.array(lengths, dtype=np.int64)
    n = len(routes)
    for k in range(n):
        if len(routes[k]) or not any(len(r) >= 2 for r in routes):
            continue
        times = fleet.ticks(lengths)
        span = int(times.max())
        drone_k = fleet.drones[k]
        start_k = np.asarray(drone_k.start, dtype=np.int64)
        home_k = np.asarray(drone_k.home, dtype=np.int64)
        best: tuple[tuple[int, int, int, int], int] | None = None
        for j, r in enumerate(routes):
            if len(r) < 2 or j == k:
                continue
            drone_j = fleet.drones[j]
            lj, back_j = fleet.view(j, r).removals()
            leg, left = fleet.entering(start_k[None, :], r)
            lk = leg[0] + fleet.own[r]
            exits = fleet.ends[r, left[0]]
            ok = ((lk + distances(exits, home_k) <= drone_k.range_cm)
                  & (lj + back_j <= drone_j.range_cm))
            others = [int(t) for x, t in enumerate(times) if x not in (j, k)]
            new_span = np.maximum(np.maximum(drone_k.ticks(lk), drone_j.ticks(lj)),
                                  max(others, default=0))
            ok &= new_span <= span
            if not ok.any():
                continue
            total = int(lengths.sum()) - int(lengths[j]) + lj + lk
            cand = np.flatnonzero(ok)
            i = int(cand[np.lexsort((cand, total[cand], new_span[cand]))[0]])
            key = (int(new_span[i]), int(total[i]), j, i)
            if best is None or key < best[0]:
                best = (key, i)
        if best is not None:
            (_, _, j, _), i = best
            r = routes[j]
            routes[k] = r[i:i + 1].copy()
            routes[j] = np.concatenate([r[:i], r[i + 1:]])
            lengths[k] = fleet.length(k, routes[k])
            lengths[j] = fleet.length(j, routes[j])
    return routes
