"""Construction for the makespan allocator: one tour through every waypoint, cut into arcs,
one arc per drone (route first, cluster second).

The cut is found by bisection on the makespan T: walking along the tour, the arc starting at
position `a` goes to the unused drone nearest to the waypoint there (or, if it cannot fly even
that one, the next nearest of a few), and grows as long as that drone can fly it (entering at
the nearer end) within T and home with its reserve. The
smallest T whose walk covers the tour wins. From a common launch point this alone reaches the
farthest-waypoint bound on PV layouts; from spread starts the drone-nearest-to-the-arc rule
keeps approach legs short. A tour can be cut anywhere (it is treated as a cycle): each
candidate rotation is one bisection, so rotations are shared out among drones.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from auction.minmax_fleet import MM_PER_M, TICKS_PER_S, Drone, Fleet, Score
from auction.routes import CM_PER_M, Ints, distances

BIG = np.iinfo(np.int64).max // 4
MAX_ROTATIONS = 24
CANDIDATES = 8  # unused drones nearest to an arc's start that may take it


def nearest_neighbour_tour(fleet: Fleet, nodes: Ints, first: Ints) -> Ints:
    """`nodes` (waypoint indices) in the order of a walk from point `first` that always goes
    to the nearest waypoint not yet visited (exact squared distances)."""
    left = np.asarray(nodes, dtype=np.int64).copy()
    pts = fleet.points[left].copy()
    order = np.empty(len(left), dtype=np.int64)
    cur = np.asarray(first, dtype=np.int64)
    for step in range(len(order)):
        diff = pts - cur
        j = int(np.argmin((diff * diff).sum(axis=1)))
        order[step] = left[j]
        cur = pts[j].copy()
        last = len(left) - 1
        left[j] = left[last]
        pts[j] = pts[last]
        left, pts = left[:last], pts[:last]
    return order


@dataclass(frozen=True)
class Split:
    """Routes cut from a tour (member order), the waypoints none could take, and the score."""

    routes: tuple[Ints, ...]
    left_out: Ints
    score: Score


class _Cutter:
    """Bisection of one rotated tour."""

    def __init__(self, fleet: Fleet, tour: Ints) -> None:
        self.fleet = fleet
        self.tour = tour
        m = len(tour)
        pts = fleet.points[tour]
        steps = distances(pts[:-1], pts[1:]) if m > 1 else np.zeros(0, dtype=np.int64)
        self.pre = np.concatenate([np.zeros(1, dtype=np.int64), np.cumsum(steps)])
        self.enter = distances(fleet.starts[:, None, :], pts[None, :, :])
        self.back = distances(fleet.homes[:, None, :], pts[None, :, :])
        self.nearest = np.argsort(self.enter, axis=0, kind="stable").T  # [a]: drones by entry

    def walk(self, limit: int, skip: bool) -> tuple[list[tuple[int, int, int, bool]], list[int]]:
        """Arcs (drone, a, b, reversed) of one walk at makespan `limit`; with `skip`, a waypoint
        nobody can take is left out instead of failing the walk (then `limit` is ignored)."""
        fleet, m = self.fleet, len(self.tour)
        used = np.zeros(len(fleet.drones), dtype=bool)
        caps = [d.range_cm if skip else min(d.range_cm, self._cm_within(d, limit))
                for d in fleet.drones]
        arcs: list[tuple[int, int, int, bool]] = []
        left_out: list[int] = []
        a = 0
        while a < m:
            chosen = None
            tried = 0
            for k in self.nearest[a]:
                if used[k]:
                    continue
                arc = self._longest(int(k), a, caps[k])
                if arc is not None:
                    chosen = (int(k), *arc)
                    break
                tried += 1
                if tried == CANDIDATES:
                    break
            if chosen is None:
                if not skip:
                    return [], [a]
                left_out.append(a)
                a += 1
                continue
            k, b, rev = chosen
            used[k] = True
            arcs.append((k, a, b, rev))
            a = b + 1
        return arcs, left_out

    @staticmethod
    def _cm_within(drone: Drone, limit: int) -> int:
        """The longest route (cm) drone flies within `limit` ticks (exact inverse of ticks)."""
        per = TICKS_PER_S * MM_PER_M // CM_PER_M
        return ((limit + 1) * drone.speed_mm_s - 1) // per - drone.committed_cm

    def _longest(self, k: int, a: int, cap: int) -> tuple[int, bool] | None:
        """The farthest b such that drone k can fly the arc a..b (either way) within `cap` cm,
        counting the way home against its range; and whether to fly it backwards."""
        if cap < 0:
            return None
        stop = int(np.searchsorted(self.pre, int(self.pre[a]) + cap, side="right"))
        span = self.pre[a:stop] - self.pre[a]
        home = self.fleet.drones[k].range_cm
        fwd = self.enter[k, a] + span
        rev = self.enter[k, a:stop] + span
        ok_f = (fwd <= cap) & (fwd + self.back[k, a:stop] <= home)
        ok_r = (rev <= cap) & (rev + self.back[k, a] <= home)
        ok = np.flatnonzero(ok_f | ok_r)
        if len(ok) == 0:
            return None
        j = int(ok[-1])
        reverse = bool(ok_r[j] and (not ok_f[j] or rev[j] < fwd[j]))
        return a + j, reverse

    def routes(self, arcs: list[tuple[int, int, int, bool]]) -> list[Ints]:
        routes = [np.zeros(0, dtype=np.int64) for _ in self.fleet.drones]
        for k, a, b, rev in arcs:
            seg = self.tour[a:b + 1]
            routes[k] = seg[::-1].copy() if rev else seg.copy()
        return routes

    def best(self, bound: int | None = None) -> Split | None:
        """The walk at the smallest makespan that covers the tour (to within 0.1 %), or, when
        energy rules that out, one that leaves out what nobody can take. With `bound`, None
        unless a walk within `bound` exists (so a rotation that cannot win costs one walk)."""
        fleet = self.fleet
        if not len(self.tour):
            empty = [np.zeros(0, dtype=np.int64) for _ in fleet.drones]
            return Split(tuple(empty), np.zeros(0, dtype=np.int64), fleet.score(empty))
        hi = max(int(d.ticks(int(self.pre[-1]) + int(self.enter[k].max())))
                 for k, d in enumerate(fleet.drones))
        if bound is not None and bound < hi:
            hi = bound
        arcs, _ = self.walk(hi, skip=False)
        if not arcs:
            if bound is not None:
                return None
            arcs, left = self.walk(BIG, skip=True)
            routes = self.routes(arcs)
            out = self.tour[left]
            return Split(tuple(routes), out, fleet.score(routes, len(out)))
        reach = np.stack([d.ticks(self.enter[k]) for k, d in enumerate(fleet.drones)])
        lo = int(reach.min(axis=0).max())
        probe = lo
        while probe < hi:  # gallop up from the reach bound, then bisect
            found, _ = self.walk(probe, skip=False)
            if found:
                hi, arcs = probe, found
                break
            lo = probe + 1
            probe = lo + max(1, (lo - 1) // 8)
        while hi - lo > max(1, hi // 1000):
            mid = (lo + hi) // 2
            found, _ = self.walk(mid, skip=False)
            if found:
                hi, arcs = mid, found
            else:
                lo = mid + 1
        routes = self.routes(arcs)
        return Split(tuple(routes), np.zeros(0, dtype=np.int64), fleet.score(routes))


def cut_tour(fleet: Fleet, tour: Ints, rotations: Sequence[int]) -> Split:
    """The best split of `tour` over the given rotations (tour positions to cut first);
    ties go to the earlier rotation. A rotation is only bisected if it can beat the best."""
    best: Split | None = None
    for r in rotations:
        bound = None if best is None or best.left_out.size else best.score[1]
        split = _Cutter(fleet, np.roll(tour, -int(r))).best(bound)
        if split is not None and (best is None or split.score < best.score):
            best = split
    if best is None:
        best = _Cutter(fleet, tour).best()
        assert best is not None
    return best


def rotations_for(fleet: Fleet, tour: Ints, most: int = MAX_ROTATIONS) -> list[int]:
    """Candidate cut positions: the tour's own start, then where it passes nearest each
    drone's start (ascending, without repeats), thinned evenly to at most `most`."""
    if not len(tour):
        return [0]
    near = distances(fleet.starts[:, None, :], fleet.points[tour][None, :, :]).argmin(axis=1)
    found = sorted({int(x) for x in near} - {0})
    if len(found) > most - 1:
        found = [found[(i * len(found)) // (most - 1)] for i in range(most - 1)]
    return [0, *found]


def insert_left_out(fleet: Fleet, routes: list[Ints], left_out: Ints) -> tuple[list[Ints], Ints]:
    """Put each left-out waypoint where it lengthens its drone's time least among positions
    from which the drone still gets home with its reserve; what fits nowhere stays out."""
    out = []
    for w in (int(x) for x in left_out):
        p = fleet.points[w]
        best: tuple[int, int, int, int] | None = None
        for k, r in enumerate(routes):
            drone = fleet.drones[k]
            path = np.vstack([np.asarray(drone.start, dtype=np.int64)[None, :], fleet.points[r]])
            legs = distances(path[:-1], path[1:])
            to_w = distances(path, p)
            added = to_w.copy()
            added[:-1] += to_w[1:] - legs
            length = int(legs.sum()) + added
            home = np.asarray(drone.home, dtype=np.int64)
            last_back = int(distances(path[-1], home))
            back = np.full(len(path), last_back, dtype=np.int64)
            back[-1] = int(distances(p, home))
            ok = np.flatnonzero(length + back <= drone.range_cm)
            if len(ok):
                ticks = drone.ticks(length[ok])
                i = int(np.lexsort((ok, length[ok], ticks))[0])
                key = (int(ticks[i]), int(length[ok][i]), k, int(ok[i]))
                if best is None or key < best:
                    best = key
        if best is None:
            out.append(w)
        else:
            routes[best[2]] = np.insert(routes[best[2]], best[3], w)
    return routes, np.asarray(out, dtype=np.int64)
