"""Exchange between two drones' routes: the local search one drone runs for a pair.

Moves: a run of 1-3 items from one route into the other (either way round), a swap of one
item each, and an exchange of route tails (2-opt*, each tail either way round); after every
accepted move both routes get 2-opt/Or-opt. A move is taken only if it lowers the pair's
(longer time, total length) lexicographically and both drones still get home with their
reserve, so the fleet's makespan never grows and the search ends. Moves are ranked in bulk
with integer arrays (with the ends each item is entered and left by now) and the chosen one is
flown by the direction rule and re-checked exactly.

A search graph holds a node per point and two per pass of both routes; a pair whose graph
would exceed `MAX_SEARCH_NODES` is left as it is (its matrix would not fit a companion
computer's memory: 3000 nodes are 72 MB).
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from auction.exact import Ints
from auction.minmax_fleet import Drone, Fleet, pair_key
from auction.routes import PathState, improve_path

TOP = 6  # candidates re-checked exactly per move family
Candidate = tuple[Ints, Ints, int, int]  # routes a and b, and the lengths they were ranked by
MAX_SEARCH_NODES = 3000


def search_nodes(fleet: Fleet, items: Ints, fixed: int) -> int:
    """Nodes a search graph over `items` and `fixed` starts and homes has."""
    passes = int((fleet.ends[items, 0] != fleet.ends[items, 1]).any(axis=1).sum())
    return fixed + len(items) + passes


class PairSearch:
    """Local search over the routes of members `a` and `b` (waypoint index arrays)."""

    def __init__(self, fleet: Fleet, a: int, route_a: Ints, b: int, route_b: Ints) -> None:
        self.da, self.db = fleet.drones[a], fleet.drones[b]
        self.nodes = np.concatenate([route_a, route_b]).astype(np.int64)
        fixed = np.array([self.da.start, self.db.start, self.da.home, self.db.home],
                         dtype=np.int64)
        self.graph, first = fleet.graph(fixed, self.nodes)
        self.d = self.graph.d
        self.end = self.graph.end
        self.pa = np.concatenate([[0], first[:len(route_a)]]).astype(np.int64)
        self.pb = np.concatenate([[1], first[len(route_a):]]).astype(np.int64)

    # ---- exact evaluation -------------------------------------------------------------------

    def _within(self, st: PathState, drone: Drone, home: int) -> bool:
        return len(st.ins) < 2 or st.length + int(self.d[st.exit_node, home]) <= drone.range_cm

    def fits_a(self, length: int, exit_node: int) -> bool:
        return length + int(self.d[exit_node, 2]) <= self.da.range_cm

    def fits_b(self, length: int, exit_node: int) -> bool:
        return length + int(self.d[exit_node, 3]) <= self.db.range_cm

    def key(self, pa: Ints, pb: Ints) -> tuple[int, int]:
        return pair_key((self.da, self.db),
                        (self.graph.state(pa).length, self.graph.state(pb).length))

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
        self.pa = improve_path(self.graph, self.pa, self.fits_a)
        self.pb = improve_path(self.graph, self.pb, self.fits_b)

    def _best_exchange(self, current: tuple[int, int]) -> tuple[Ints, Ints] | None:
        best: tuple[tuple[int, int], Ints, Ints] | None = None
        sa, sb = self.graph.state(self.pa), self.graph.state(self.pb)
        pair = (self.da, self.db)
        for pa, pb, ranked_a, ranked_b in self._candidates(sa, sb):
            if pair_key(pair, (int(ranked_a), int(ranked_b))) >= current:
                continue  # as ranked it does not improve (exact for points)
            ta, tb = self.graph.state(pa), self.graph.state(pb)
            if not (self._within(ta, self.da, 2) and self._within(tb, self.db, 3)):
                continue
            k = pair_key(pair, (ta.length, tb.length))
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

    def _candidates(self, sa: PathState, sb: PathState) -> Iterator[Candidate]:
        """Exchanged routes with the lengths they were ranked by."""
        yield from self._relocations(self.pa, sa, self.pb, sb, False)
        yield from self._relocations(self.pb, sb, self.pa, sa, True)
        yield from self._swaps(sa, sb)
        yield from self._tail_exchanges(sa, sb)

    def _relocations(self, src: Ints, ss: PathState, dst: Ints, sd: PathState,
                     swapped: bool) -> Iterator[Candidate]:
        d, end, own = self.d, self.end, self.graph.own
        ks, kd = len(src) - 1, len(dst) - 1
        if ks < 1:
            return
        ls, ld = ss.length, sd.length
        s_in, s_out = np.append(ss.ins, end), np.append(ss.outs, end)
        d_in, d_out = np.append(sd.ins, end), np.append(sd.outs, end)
        a, b = d_out[:kd + 1], d_in[1:kd + 2]
        base = d[a, b]
        for length in range(1, min(3, ks) + 1):
            at = np.arange(1, ks - length + 2)
            first, last = s_in[at], s_out[at + length - 1]
            inner = np.zeros(len(at), dtype=np.int64)
            for t in range(length - 1):
                inner += d[s_out[at + t], s_in[at + t + 1]]
            for t in range(length):
                inner += own[src[at + t]]
            gain = (d[s_out[at - 1], first] + inner + d[last, s_in[at + length]]
                    - d[s_out[at - 1], s_in[at + length]])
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
                ls2, ld2 = int(new_s[i, j]), int(new_d[i, j])
                yield (dst2, src2, ld2, ls2) if swapped else (src2, dst2, ls2, ld2)

    def _swaps(self, sa: PathState, sb: PathState) -> Iterator[Candidate]:
        d, end, own = self.d, self.end, self.graph.own
        pa, pb = self.pa, self.pb
        ka, kb = len(pa) - 1, len(pb) - 1
        if ka < 1 or kb < 1:
            return
        a_in, a_out = np.append(sa.ins, end), np.append(sa.outs, end)
        b_in, b_out = np.append(sb.ins, end), np.append(sb.outs, end)
        ua, xa_in, xa_out, wa = a_out[:ka], a_in[1:ka + 1], a_out[1:ka + 1], a_in[2:ka + 2]
        ub, xb_in, xb_out, wb = b_out[:kb], b_in[1:kb + 1], b_out[1:kb + 1], b_in[2:kb + 2]
        own_a, own_b = own[pa[1:]], own[pb[1:]]
        old_a = d[ua, xa_in] + d[xa_out, wa] + own_a
        old_b = d[ub, xb_in] + d[xb_out, wb] + own_b
        new_a = (sa.length + d[ua[:, None], xb_in[None, :]] + d[xb_out[None, :], wa[:, None]]
                 + own_b[None, :] - old_a[:, None])
        new_b = (sb.length + d[ub[None, :], xa_in[:, None]] + d[xa_out[:, None], wb[None, :]]
                 + own_a[:, None] - old_b[None, :])
        for flat in self._ranked(new_a, new_b):
            i, j = divmod(int(flat), kb)
            a2, b2 = pa.copy(), pb.copy()
            a2[i + 1], b2[j + 1] = pb[j + 1], pa[i + 1]
            yield a2, b2, int(new_a[i, j]), int(new_b[i, j])

    def _tail_exchanges(self, sa: PathState, sb: PathState) -> Iterator[Candidate]:
        d, own = self.d, self.graph.own
        pa, pb = self.pa, self.pb
        ka, kb = len(pa) - 1, len(pb) - 1
        pre_a = np.concatenate([[0], np.cumsum(d[sa.outs[:-1], sa.ins[1:]] + own[pa[1:]])]
                               ).astype(np.int64)
        pre_b = np.concatenate([[0], np.cumsum(d[sb.outs[:-1], sb.ins[1:]] + own[pb[1:]])]
                               ).astype(np.int64)
        cut_a, cut_b = np.arange(ka + 1), np.arange(kb + 1)  # keep pa[:i+1], pb[:j+1]
        has_a, has_b = cut_a < ka, cut_b < kb
        next_a, next_b = np.minimum(cut_a + 1, ka), np.minimum(cut_b + 1, kb)
        tail_a = pre_a[-1] - pre_a[next_a] + np.where(has_a, own[pa[next_a]], 0)
        tail_b = pre_b[-1] - pre_b[next_b] + np.where(has_b, own[pb[next_b]], 0)
        for rev_a in (False, True):
            for rev_b in (False, True):
                head_b = np.full(kb + 1, sb.outs[-1]) if rev_b else sb.ins[next_b]
                head_a = np.full(ka + 1, sa.outs[-1]) if rev_a else sa.ins[next_a]
                join_a = np.where(has_b[None, :], d[sa.outs[cut_a][:, None], head_b[None, :]], 0)
                join_b = np.where(has_a[:, None], d[sb.outs[cut_b][None, :], head_a[:, None]], 0)
                new_a = pre_a[:, None] + join_a + np.where(has_b, tail_b, 0)[None, :]
                new_b = pre_b[None, :] + join_b + np.where(has_a, tail_a, 0)[:, None]
                for flat in self._ranked(new_a, new_b):
                    i, j = divmod(int(flat), kb + 1)
                    ta = pa[i + 1:][::-1] if rev_a else pa[i + 1:]
                    tb = pb[j + 1:][::-1] if rev_b else pb[j + 1:]
                    yield (np.concatenate([pa[:i + 1], tb]), np.concatenate([pb[:j + 1], ta]),
                           int(new_a[i, j]), int(new_b[i, j]))


def improve_pair(fleet: Fleet, a: int, route_a: Ints, b: int, route_b: Ints, *,
                 budget: int) -> tuple[Ints, Ints]:
    """Members a's and b's routes after the pair search (unchanged if nothing improves, or if
    the pair is too large to search)."""
    items = np.concatenate([route_a, route_b]).astype(np.int64)
    if search_nodes(fleet, items, 4) > MAX_SEARCH_NODES:
        return route_a, route_b
    search = PairSearch(fleet, a, route_a, b, route_b)
    search.run(budget)
    return search.routes()


def improve_route(fleet: Fleet, k: int, route: Ints) -> Ints:
    """Member k's route after 2-opt/Or-opt within it (its own start, its own energy bound)."""
    route = np.asarray(route, dtype=np.int64)
    if search_nodes(fleet, route, 2) > MAX_SEARCH_NODES:
        return route
    drone = fleet.drones[k]
    graph, first = fleet.graph(np.array([drone.start, drone.home], dtype=np.int64), route)
    d = graph.d

    def fits(length: int, exit_node: int) -> bool:
        return length + int(d[exit_node, 1]) <= drone.range_cm

    path = improve_path(graph, np.concatenate([[0], first]).astype(np.int64), fits)
    return route[path[1:] - 2]
