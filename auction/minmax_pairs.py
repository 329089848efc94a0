"""Exchange between two drones' routes: the local search one drone runs for a pair.

Moves: a run of 1-3 waypoints from one route into the other (either way round), a swap of
one waypoint each, and an exchange of route tails (2-opt*, each tail either way round); after
every accepted move both routes get 2-opt/Or-opt. A move is taken only if it lowers the pair's
(longer time, total length) lexicographically and both drones still get home with their
reserve, so the fleet's makespan never grows and the search ends. Moves are ranked in bulk
with integer arrays and the chosen one is re-checked exactly.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from auction.minmax_fleet import Drone, Fleet, pair_key
from auction.routes import Ints, improve_path, matrix_with_end, path_length

TOP = 6  # candidates re-checked exactly per move family


class PairSearch:
    """Local search over the routes of members `a` and `b` (waypoint index arrays)."""

    def __init__(self, fleet: Fleet, a: int, route_a: Ints, b: int, route_b: Ints) -> None:
        self.da, self.db = fleet.drones[a], fleet.drones[b]
        self.nodes = np.concatenate([route_a, route_b]).astype(np.int64)
        pts = np.vstack([
            np.array([self.da.start, self.db.start, self.da.home, self.db.home], dtype=np.int64),
            fleet.points[self.nodes],
        ])
        self.d = matrix_with_end(pts)
        self.end = len(self.d) - 1
        first = 4 + np.arange(len(route_a) + len(route_b), dtype=np.int64)
        self.pa = np.concatenate([[0], first[:len(route_a)]]).astype(np.int64)
        self.pb = np.concatenate([[1], first[len(route_a):]]).astype(np.int64)

    # ---- exact evaluation -------------------------------------------------------------------

    def _within(self, path: Ints, length: int, drone: Drone, home: int) -> bool:
        return len(path) < 2 or length + int(self.d[path[-1], home]) <= drone.range_cm

    def _fits(self, path: Ints, drone: Drone, home: int) -> bool:
        return self._within(path, path_length(self.d, path), drone, home)

    def fits_a(self, path: Ints) -> bool:
        return self._fits(path, self.da, 2)

    def fits_b(self, path: Ints) -> bool:
        return self._fits(path, self.db, 3)

    def key(self, pa: Ints, pb: Ints) -> tuple[int, int]:
        return pair_key((self.da, self.db), (path_length(self.d, pa), path_length(self.d, pb)))

    def routes(self) -> tuple[Ints, Ints]:
        """The current routes as waypoint indices."""
        return self.nodes[self.pa[1:] - 4], self.nodes[self.pb[1:] - 4]

    # ---- the search ---------------------------------------------------------------------------

    def run(self, budget: int) -> int:
        """Improve for at most `budget` accepted exchanges; returns how many were made."""
        self._polish()
        made = 0
        current = self.key(self.pa, self.pb)
        while made < budget:
            step = self._best_exchange(current)
            if step is None:
                break
            self.pa, self.pb = step
            self._polish()
            current = self.key(self.pa, self.pb)
            made += 1
        return made

    def _polish(self) -> None:
        self.pa = improve_path(self.d, self.pa, self.fits_a)
        self.pb = improve_path(self.d, self.pb, self.fits_b)

    def _best_exchange(self, current: tuple[int, int]) -> tuple[Ints, Ints] | None:
        best: tuple[tuple[int, int], Ints, Ints] | None = None
        for pa, pb in self._candidates():
            la, lb = path_length(self.d, pa), path_length(self.d, pb)
            if not (self._within(pa, la, self.da, 2) and self._within(pb, lb, self.db, 3)):
                continue
            k = pair_key((self.da, self.db), (la, lb))
            if k < current and (best is None or k < best[0]):
                best = (k, pa, pb)
        return None if best is None else (best[1], best[2])

    def _ranked(self, len_a: Ints, len_b: Ints) -> Ints:
        """Flat indices of the TOP best (max time, total) entries, best first."""
        ta, tb = self.da.ticks(len_a), self.db.ticks(len_b)
        mx, total = np.maximum(ta, tb).ravel(), (len_a + len_b).ravel()
        if len(mx) > TOP:
            cut = np.partition(mx, TOP - 1)[TOP - 1]
            pool = np.flatnonzero(mx <= cut)
        else:
            pool = np.arange(len(mx))
        order = np.lexsort((pool, total[pool], mx[pool]))
        return pool[order[:TOP]]

    def _candidates(self) -> Iterator[tuple[Ints, Ints]]:
        yield from self._relocations(self.pa, self.pb, False)
        yield from self._relocations(self.pb, self.pa, True)
        yield from self._swaps()
        yield from self._tail_exchanges()

    def _relocations(self, src: Ints, dst: Ints, swapped: bool) -> Iterator[tuple[Ints, Ints]]:
        d, end = self.d, self.end
        ks, kd = len(src) - 1, len(dst) - 1
        if ks < 1:
            return
        ls, ld = path_length(d, src), path_length(d, dst)
        fs, fd = np.append(src, end), np.append(dst, end)
        a, b = fd[:kd + 1], fd[1:kd + 2]
        base = d[a, b]
        for length in range(1, min(3, ks) + 1):
            at = np.arange(1, ks - length + 2)
            first, last = fs[at], fs[at + length - 1]
            inner = np.zeros(len(at), dtype=np.int64)
            for t in range(length - 1):
                inner += d[fs[at + t], fs[at + t + 1]]
            gain = d[fs[at - 1], first] + inner + d[last, fs[at + length]] - d[fs[at - 1],
                                                                                 fs[at + length]]
            fwd = d[a[None, :], first[:, None]] + d[last[:, None], b[None, :]] - base[None, :]
            rev = d[a[None, :], last[:, None]] + d[first[:, None], b[None, :]] - base[None, :]
            new_s = np.broadcast_to((ls - gain)[:, None], fwd.shape)
            new_d = ld + np.minimum(fwd, rev) + inner[:, None]
            ranked = (self._ranked(new_d, new_s) if swapped else self._ranked(new_s, new_d))
            for flat in ranked:
                i, j = divmod(int(flat), kd + 1)
                s = int(at[i])
                seg = src[s:s + length]
                if rev[i, j] < fwd[i, j]:
                    seg = seg[::-1]
                src2 = np.concatenate([src[:s], src[s + length:]])
                dst2 = np.concatenate([dst[:j + 1], seg, dst[j + 1:]])
                yield (dst2, src2) if swapped else (src2, dst2)

    def _swaps(self) -> Iterator[tuple[Ints, Ints]]:
        d, end = self.d, self.end
        pa, pb = self.pa, self.pb
        ka, kb = len(pa) - 1, len(pb) - 1
        if ka < 1 or kb < 1:
            return
        fa, fb = np.append(pa, end), np.append(pb, end)
        ua, xa, wa = fa[:ka], fa[1:ka + 1], fa[2:ka + 2]
        ub, xb, wb = fb[:kb], fb[1:kb + 1], fb[2:kb + 2]
        old_a = d[ua, xa] + d[xa, wa]
        old_b = d[ub, xb] + d[xb, wb]
        new_a = path_length(d, pa) + d[ua[:, None], xb[None, :]] + d[xb[None, :], wa[:, None]] \
            - old_a[:, None]
        new_b = path_length(d, pb) + d[ub[None, :], xa[:, None]] + d[xa[:, None], wb[None, :]] \
            - old_b[None, :]
        for flat in self._ranked(new_a, new_b):
            i, j = divmod(int(flat), kb)
            a2, b2 = pa.copy(), pb.copy()
            a2[i + 1], b2[j + 1] = pb[j + 1], pa[i + 1]
            yield a2, b2

    def _tail_exchanges(self) -> Iterator[tuple[Ints, Ints]]:
        d = self.d
        pa, pb = self.pa, self.pb
        ka, kb = len(pa) - 1, len(pb) - 1
        pre_a = np.concatenate([[0], np.cumsum(d[pa[:-1], pa[1:]])]).astype(np.int64)
        pre_b = np.concatenate([[0], np.cumsum(d[pb[:-1], pb[1:]])]).astype(np.int64)
        cut_a, cut_b = np.arange(ka + 1), np.arange(kb + 1)  # keep pa[:i+1], pb[:j+1]
        tail_a = pre_a[-1] - pre_a[np.minimum(cut_a + 1, ka)]
        tail_b = pre_b[-1] - pre_b[np.minimum(cut_b + 1, kb)]
        has_a, has_b = cut_a < ka, cut_b < kb
        for rev_a in (False, True):
            for rev_b in (False, True):
                head_b = np.full(kb + 1, pb[-1]) if rev_b else pb[np.minimum(cut_b + 1, kb)]
                head_a = np.full(ka + 1, pa[-1]) if rev_a else pa[np.minimum(cut_a + 1, ka)]
                join_a = np.where(has_b[None, :], d[pa[cut_a][:, None], head_b[None, :]], 0)
                join_b = np.where(has_a[:, None], d[pb[cut_b][None, :], head_a[:, None]], 0)
                new_a = pre_a[:, None] + join_a + np.where(has_b, tail_b, 0)[None, :]
                new_b = pre_b[None, :] + join_b + np.where(has_a, tail_a, 0)[:, None]
                for flat in self._ranked(new_a, new_b):
                    i, j = divmod(int(flat), kb + 1)
                    ta = pa[i + 1:][::-1] if rev_a else pa[i + 1:]
                    tb = pb[j + 1:][::-1] if rev_b else pb[j + 1:]
                    yield np.concatenate([pa[:i + 1], tb]), np.concatenate([pb[:j + 1], ta])


def improve_pair(fleet: Fleet, a: int, route_a: Ints, b: int, route_b: Ints, *,
                 budget: int) -> tuple[Ints, Ints]:
    """Members a's and b's routes after the pair search (unchanged if nothing improves)."""
    search = PairSearch(fleet, a, route_a, b, route_b)
    search.run(budget)
    return search.routes()


def improve_route(fleet: Fleet, k: int, route: Ints) -> Ints:
    """Member k's route after 2-opt/Or-opt within it (its own start, its own energy bound)."""
    drone = fleet.drones[k]
    pts = np.vstack([np.array([drone.start, drone.home], dtype=np.int64), fleet.points[route]])
    d = matrix_with_end(pts)

    def fits(path: Ints) -> bool:
        return path_length(d, path) + int(d[path[-1], 1]) <= drone.range_cm

    path = improve_path(d, np.concatenate([[0], 2 + np.arange(len(route))]).astype(np.int64),
                        fits)
    return np.asarray(route, dtype=np.int64)[path[1:] - 2]
