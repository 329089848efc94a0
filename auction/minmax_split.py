"""Construction for the makespan allocator: one tour through every waypoint, cut into arcs,
one arc per drone (route first, cluster second).

The tour is a nearest-neighbour walk that goes to the item with the nearest end, enters it by
the direction rule and leaves it by the other end, so on parallel lines it is a serpentine.
The cut is found by bisection on the makespan T: walking along the tour, the arc starting at
position `a` goes to the unused drone nearest to the waypoint there (or, if it cannot fly even
that one, the next nearest of a few), and grows as long as that drone can fly it (from either
end of the arc, each item by the direction rule) within T and home with its reserve. An arc's
cost is exact (a `Cascade` per direction of the tour), so every route the cut makes fits. The
smallest T whose walk covers the tour wins. From a common launch point this alone reaches the
farthest-waypoint bound on PV layouts; from spread starts the drone-nearest-to-the-arc rule
keeps approach legs short. A tour can be cut anywhere (it is treated as a cycle): each
candidate rotation is one bisection, so rotations are shared out among drones.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from auction.exact import CM_PER_M, Ints, distances, rounded_root
from auction.minmax_fleet import MM_PER_M, Fleet, Score
from auction.passes import SECOND, Cascade, entry_ends, pass_lengths, sequence_legs
from auction.sortie_clock import ON_SITE_CM, TICKS_PER_S

BIG = np.iinfo(np.int64).max // 4
MAX_ROTATIONS = 24
CANDIDATES = 8  # unused drones nearest to an arc's start that may take it
FASTEST_MARGIN = 1.25
"""With sorties, an arc within a time is at most this much longer than that time at the
fastest speed (a bound on how far the cut looks: run-ups, rounding)."""


def nearest_neighbour_tour(fleet: Fleet, nodes: Ints, first: Ints) -> Ints:
    """`nodes` (waypoint indices) in the order of a walk from point `first` that always goes
    to the item with the nearest end not yet visited (exact squared distances), entering it by
    the direction rule and leaving it by its other end."""
    left = np.asarray(nodes, dtype=np.int64).copy()
    pts = fleet.points[left].copy()
    seconds = None if fleet.plain else fleet.ends[left, 1].copy()
    order = np.empty(len(left), dtype=np.int64)
    cur = np.asarray(first, dtype=np.int64)
    for step in range(len(order)):
        diff = pts - cur
        near = (diff * diff).sum(axis=1)
        if seconds is None:
            j = int(np.argmin(near))
            cur = pts[j].copy()
        else:
            diff2 = seconds - cur
            near2 = (diff2 * diff2).sum(axis=1)
            j = int(np.argmin(np.minimum(near, near2)))
            entry = entry_ends(rounded_root(near[j]), rounded_root(near2[j]))
            cur = (pts[j] if entry == SECOND else seconds[j]).copy()
        order[step] = left[j]
        last = len(left) - 1
        left[j] = left[last]
        pts[j] = pts[last]
        left, pts = left[:last], pts[:last]
        if seconds is not None:
            seconds[j] = seconds[last]
            seconds = seconds[:last]
    return order


@dataclass(frozen=True)
class Split:
    """Routes cut from a tour (member order), the waypoints none could take, and the score."""

    routes: tuple[Ints, ...]
    left_out: Ints
    score: Score


class _Cutter:
    """Bisection of one rotated tour. An arc is flown by the direction rule, forwards (tour
    order) or backwards, so its cost is exact (`Cascade` per direction)."""

    def __init__(self, fleet: Fleet, tour: Ints) -> None:
        self.fleet = fleet
        self.tour = tour
        ends, own = fleet.ends[tour], fleet.own[tour]
        self.own = own
        self.fwd = Cascade(sequence_legs(ends), own)
        self.bwd = Cascade(sequence_legs(ends[::-1]), own[::-1])
        gaps = self.fwd_gaps(ends)
        # lower bound of flying tour[a..b] either way (stop of the arc search)
        self.pre = np.concatenate([np.zeros(1, dtype=np.int64), np.cumsum(gaps)])
        self.enter, left_by = fleet.entering(fleet.starts, tour)
        self.exit_first = left_by  # [k, a]: end tour[a] is left by when drone k enters it
        self.back = distances(ends[None, :, :, :], fleet.homes[:, None, None, :])
        self.nearest = np.argsort(self.enter, axis=0, kind="stable").T  # [a]: drones by entry
        self.sorties = None if fleet.clocks is None else _ArcSorties(fleet, tour, self)

    @staticmethod
    def fwd_gaps(ends: Ints) -> Ints:
        """For consecutive items: the least leg between them plus the shorter one's length."""
        if len(ends) < 2:
            return np.zeros(0, dtype=np.int64)
        legs = distances(ends[:-1, :, None, :], ends[1:, None, :, :]).reshape(-1, 4).min(axis=1)
        own = pass_lengths(ends)
        return np.asarray(legs + np.minimum(own[:-1], own[1:]), dtype=np.int64)

    def walk(self, limit: int, skip: bool) -> tuple[list[tuple[int, int, int, bool]], list[int]]:
        """Arcs (drone, a, b, reversed) of one walk at makespan `limit`; with `skip`, a waypoint
        nobody can take is left out instead of failing the walk (then `limit` is ignored)."""
        fleet, m = self.fleet, len(self.tour)
        used = np.zeros(len(fleet.drones), dtype=bool)
        caps = [d.range_cm if skip else min(d.range_cm, self._cm_within(k, limit))
                for k, d in enumerate(fleet.drones)]
        arcs: list[tuple[int, int, int, bool]] = []
        left_out: list[int] = []
        a = 0
        while a < m:
            chosen = None
            tried = 0
            for k in self.nearest[a]:
                if used[k]:
                    continue
                arc = self._longest(int(k), a, caps[k], None if skip else limit)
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

    def _cm_within(self, k: int, limit: int) -> int:
        """The longest route (cm) member k flies within `limit` ticks (exact inverse of ticks;
        with sorties a bound: nothing is flown faster than its fastest speed)."""
        drone = self.fleet.drones[k]
        if self.sorties is not None:
            return self.sorties.cm_within(k, limit)
        per = TICKS_PER_S * MM_PER_M // CM_PER_M
        return ((limit + 1) * drone.speed_mm_s - 1) // per - drone.committed_cm

    def _longest(self, k: int, a: int, cap: int, limit: int | None) -> tuple[int, bool] | None:
        """The farthest b such that drone k can fly the arc a..b (either way) within `cap` cm
        (with sorties: their time within `limit` ticks), counting the way home against its
        range; and whether to fly it backwards."""
        if cap < 0:
            return None
        m = len(self.tour)
        stop = int(np.searchsorted(self.pre, int(self.pre[a]) + cap, side="right"))
        bs = np.arange(a, stop)
        home = self.fleet.drones[k].range_cm
        base = self.enter[k, a] + self.own[a]
        span_f, end_f = self.fwd.stretch(a, self.exit_first[k, a], bs)
        fwd = base + span_f
        ok_f = (fwd <= cap) & (fwd + self.back[k, bs, end_f] <= home)
        span_r, end_r = self.bwd.stretch(m - 1 - bs, self.exit_first[k, bs], m - 1 - a)
        rev = self.enter[k, bs] + self.own[bs] + span_r
        ok_r = (rev <= cap) & (rev + self.back[k, a, end_r] <= home)
        if self.sorties is not None and limit is not None:
            shorter = self.sorties.cm_ticks(k, rev - fwd)  # backwards: this much more
            timed = self.sorties.arc_ticks(k, a, bs, limit - min(0, int(shorter.min())))
            ok_f &= timed <= limit
            ok_r &= timed + shorter <= limit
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
        whole = max(int(self.fwd.stretch(0, end, len(self.tour) - 1)[0]) for end in (0, 1))
        if self.sorties is None:
            hi = max(int(d.ticks(whole + int(self.own[0]) + int(self.enter[k].max())))
                     for k, d in enumerate(fleet.drones))
        else:
            hi = self.sorties.whole_ticks()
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
        if self.sorties is None:
            reach = np.stack([d.ticks(self.enter[k] + self.own)
                              for k, d in enumerate(fleet.drones)])
        else:
            reach = self.sorties.reach_ticks()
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


class _ArcSorties:
    """Arc times with sorties for the cut (`auction.sortie_clock`), as estimates: the
    directions of the tour flown forwards, a backwards arc as long in time as forwards plus
    its extra length at cruise. The split the cut returns is scored exactly."""

    def __init__(self, fleet: Fleet, tour: Ints, cutter: _Cutter) -> None:
        assert fleet.clocks is not None
        self.fleet, self.clocks, self.cutter = fleet, fleet.clocks, cutter
        ends, own, fwd = fleet.ends[tour], fleet.own[tour], cutter.fwd
        m = len(tour)
        idx = np.arange(m)
        homes = fleet.homes
        entries = ends[idx, fwd.entries]
        self.items = np.stack([c.items(fwd.legs, own) for c in self.clocks])
        self.restarts = np.stack([c.items(distances(entries, h), own)
                                  for c, h in zip(self.clocks, homes, strict=True)])
        exits_back = cutter.back[:, idx, fwd.exits] if m else np.zeros((len(homes), 0),
                                                                        dtype=np.int64)
        self.returns = np.stack([c.returns(exits_back[k]) for k, c in enumerate(self.clocks)])
        # [k, a]: an arc's first item as member k enters it from its start, and home from it
        n = len(fleet.drones)
        left = cutter.back[np.arange(n)[:, None], idx[None, :], cutter.exit_first]
        self.first = np.stack([c.items(cutter.enter[k], own) for k, c in enumerate(self.clocks)])
        self.first_back = np.stack([c.returns(left[k]) for k, c in enumerate(self.clocks)])
        self.grounded = [int(distances(np.asarray(d.start), np.asarray(d.home))) <= ON_SITE_CM
                         for d in fleet.drones]
        speeds = [max(c.terms.cruise_m_s, c.pass_m_s, c.terms.model.return_m_s)
                  for c in self.clocks]
        self.cm_per_tick = [s * CM_PER_M * FASTEST_MARGIN / TICKS_PER_S for s in speeds]

    def cm_within(self, k: int, limit: int) -> int:
        return int(limit * self.cm_per_tick[k]) + 1

    def cm_ticks(self, k: int, cm: Ints) -> Ints:
        """Ticks of `cm` more at cruise."""
        per_s = self.clocks[k].terms.cruise_m_s * CM_PER_M
        return np.asarray(np.asarray(cm) * TICKS_PER_S // max(1, round(per_s)), dtype=np.int64)

    def arc_ticks(self, k: int, a: int, bs: Ints, limit: int) -> Ints:
        """Member k's time (ticks, its sorties) for the arc a..b flown forwards, each b of
        `bs` (ascending from a); over `limit`: more than `limit`."""
        if not len(bs):
            return np.zeros(0, dtype=np.int64)
        stop = int(bs[-1]) + 1
        clock = self.clocks[k]
        items = self.items[k, a:stop].copy()
        items[0] = self.first[k, a]
        returns = self.returns[k, a:stop].copy()
        returns[0] = self.first_back[k, a]
        drone = self.fleet.drones[k]
        committed = int(drone.ticks(0))
        out = clock.prefix_ticks(items, self.restarts[k, a:stop], returns,
                                 first_from_ground=self.grounded[k],
                                 battery_pct=drone.battery_pct, limit=limit - committed)
        out += committed
        return out[np.asarray(bs) - a]

    def whole_ticks(self) -> int:
        """The most any member takes for the whole tour forwards (an upper bound to search)."""
        m = len(self.cutter.tour)
        unbounded = int(np.iinfo(np.int64).max // 4)
        return max(int(self.arc_ticks(k, 0, np.array([m - 1]), unbounded)[0])
                   for k in range(len(self.clocks)))

    def reach_ticks(self) -> Ints:
        """[k, i]: member k's time for a route of item i alone (a lower bound to search)."""
        cutter = self.cutter
        rows = []
        for k, (clock, drone) in enumerate(zip(self.clocks, self.fleet.drones, strict=True)):
            back = cutter.back[k, np.arange(len(cutter.tour)), cutter.exit_first[k]]
            base = clock.takeoff if self.grounded[k] else 0
            rows.append(base + clock.items(cutter.enter[k], cutter.own)
                        + clock.returns(back) + int(drone.ticks(0)))
        return np.stack(rows)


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
    near = fleet.entering(fleet.starts, tour)[0].argmin(axis=1)
    found = sorted({int(x) for x in near} - {0})
    if len(found) > most - 1:
        found = [found[(i * len(found)) // (most - 1)] for i in range(most - 1)]
    return [0, *found]


def insert_left_out(fleet: Fleet, routes: list[Ints], left_out: Ints) -> tuple[list[Ints], Ints]:
    """Put each left-out waypoint (in order) where it lengthens its drone's time least among
    positions from which the drone still gets home with its reserve (ties: lower member, then
    earlier position); what fits nowhere stays out."""
    left_out = np.asarray(left_out, dtype=np.int64)
    out = []
    best_at = [_cheapest_insertions(fleet, k, r, left_out) for k, r in enumerate(routes)]
    for t, w in enumerate(int(x) for x in left_out):
        best: tuple[int, int, int, int] | None = None
        for k, (length, pos) in enumerate(best_at):
            if length[t] >= 0:
                key = (int(fleet.drones[k].ticks(int(length[t]))), int(length[t]), k,
                       int(pos[t]))
                if best is None or key < best:
                    best = key
        if best is None:
            out.append(w)
            continue
        k = best[2]
        routes[k] = np.insert(routes[k], best[3], w)
        length, pos = _cheapest_insertions(fleet, k, routes[k], left_out[t + 1:])
        best_at[k] = (np.concatenate([np.zeros(t + 1, dtype=np.int64), length]),
                      np.concatenate([np.zeros(t + 1, dtype=np.int64), pos]))
    return routes, np.asarray(out, dtype=np.int64)


def _cheapest_insertions(fleet: Fleet, k: int, route: Ints, items: Ints) -> tuple[Ints, Ints]:
    """For each of `items`: the shortest length of member k's route with it inserted where the
    drone still gets home with its reserve (-1: nowhere), and that position (the first on a
    tie). Positions a lower bound already rules out are not priced."""
    if not len(items):
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    drone, view, n = fleet.drones[k], fleet.view(k, route), len(route)
    bound = view.insertion_floor()[None, :] + fleet.own[items][:, None]
    ends = fleet.ends[items]
    bound[:, 0] += distances(np.asarray(drone.start, dtype=np.int64), ends).min(axis=1)
    bound[:, n] += distances(np.asarray(drone.home, dtype=np.int64), ends).min(axis=1)
    which, at = np.nonzero(bound <= drone.range_cm)
    length, back = view.insertions(at, items[which])
    ok = length + back <= drone.range_cm
    table = np.full((len(items), n + 1), BIG, dtype=np.int64)
    table[which[ok], at[ok]] = length[ok]
    pos = np.argmin(table, axis=1)
    best = table[np.arange(len(items)), pos]
    return np.where(best < BIG, best, -1).astype(np.int64), pos.astype(np.int64)
