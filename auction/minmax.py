"""Plugin `minmax`: allocation for the shortest mission (makespan), the fleet's default.

Why not the paper's rule. `sga` gives each waypoint to whoever is nearest to it, one per
round; from a common launch point the drone that wins first stays nearest to everything and
takes almost all (6 drones, 108 rows: one drone gets 101, makespan 3.3x OR-Tools min-max
routing), and its one-claim rounds cost N=20/M=1000 about a minute over Zenoh.

The core makes every member hold every member's bid of a round before it closes the round, so
whatever follows deterministically from the StartAuction and the rounds' bids is computed the
same by every member; work that only shapes one member's own bid is divided among members.
The rounds:

* round 0, states and candidates: every member bids its own fresh state (position, home,
  energy range, speed, committed work; integers), so routes start where the drones are now.
  The first `builders()` members also each bid a whole candidate allocation: a
  nearest-neighbour tour through every waypoint from a different first point, cut into one
  arc per drone by bisection on the makespan (`auction.minmax_split`). Every member scores
  the candidates exactly with the agreed states and keeps the best (ties: lower member).
* exchange rounds (at most `improve_rounds()`): from the agreed routes every member derives
  the same plan (`auction.minmax_plan`): longest route first, each paired with the route that
  could help it most; the pair's lower member runs the pair search (`auction.minmax_pairs`:
  moves of 1-3 waypoints, swaps, tail exchanges, 2-opt/Or-opt) and bids both new routes; an
  unpaired drone bids its own route after 2-opt/Or-opt. Everyone checks each proposal (the
  same waypoints, within energy, strictly better (longer time, total) for its pair) and
  applies it. It ends when nothing is left to try or the rounds are used up; then an idle
  drone takes a waypoint from a busy one if the makespan does not grow, and waypoints left
  out for energy are tried once more.

Evidence (bench/bench_auction.py, sections 4-7, PV-plant layouts, OR-Tools min-max routing
with guided local search given 60 s per instance, 300 s at M=1000):
* the construction does the work: from a common launch point it reaches the lower bound
  (farthest waypoint) at N=5/M=30, N=10/M=200 and N=20/M=1000 and is 1.02x OR-Tools at
  N=6/M=108; from spread starts 1.00x, 1.04x and 0.89x OR-Tools at M=30, 108, 200. Trying
  every drone's projection onto the tour as the cut point was worth up to 6 % at M=1000.
* the exchange rounds did not shorten the makespan on those instances; they balance the
  other routes (leximax: the pair's longer route first), which is what keeps drones from
  idling beside loaded ones, at a cost in total distance (up to 1.47x OR-Tools' total where
  the makespan is already at the bound). They are kept few on large instances.
* rejected: a min-max sequential insertion auction (each waypoint to the drone whose route
  time after inserting it is lowest) reached 2.1-2.9x the lower bound, because far waypoints
  are left to the end; re-cutting the union of two routes along a fresh tour improved some
  pairs but never the makespan (N=6/M=108, N=10/M=200).
* convergence over Zenoh on loopback (2 cores): N=20/M=1000 in about 1 s with ~135 messages
  (N per round: O(N) per auction, against sga's N*M).

Passes (bench sections 8-10: fixed-tilt and tracker plants, one line per row cut at the
roads, OR-Tools with each pass as two alternative directed nodes, free to pick directions the
fleet's rule would not): every step enters a pass by the direction rule (`auction.passes`), so
the routes the members agree on are the ones the executors fly. Makespan 0.94-1.00x OR-Tools on
100-1000 passes with 2-20 drones, common and spread launches (1.02-1.17x the lower bound), 1.07x
and 1.02x the bound at N=20/3000 passes. At that size the StartAuction is 193 kB and the largest
bid 6.2 kB, 4 rounds, at most 0.5-1.5 s of one member's CPU on a desktop core (1.2 s with
batteries that bind and 1800 of the 3000 passes left out), 8-9 s over Zenoh with 20 processes
on 2 cores.

Sorties (a StartAuction with `sorties`, battery swaps on): a drone's time is its route
flown in sorties (`auction.sortie_clock`: the executor's cut, every return, landing, swap and
take-off; returns to its own home) and the makespan the last landing with the swaps queued
for the crews of each drone's launch site (`auction.crews`: the homes tell the sites). The cut
bisects on estimated sortie times (the tour's directions), candidates and pair exchanges are
scored exactly; the pair search itself still ranks moves by length, its proposals are kept
only if the sortie-priced makespan (then the pair's longer time, then the total) improves.
bench/bench_sorties.py has the figures.

Energy: a route is only kept if its drone can fly it and get home with its reserve; a
waypoint that fits nowhere is left unassigned. Decisions use integer centimetres and ticks
(`auction.exact`), so members on different CPUs agree bit for bit; the digest check
catches any divergence.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import ClassVar

import msgspec
import numpy as np
from numpy.typing import NDArray

from auction.costs import DroneState
from auction.exact import Ints, distances, to_cm
from auction.minmax_fleet import Drone, Fleet, Score, pair_key
from auction.minmax_pairs import improve_pair, improve_route
from auction.minmax_plan import Plan, PlanHistory, plan_round, settle_idle
from auction.minmax_sorties import relieve_swaps
from auction.minmax_split import (
    cut_tour,
    insert_left_out,
    nearest_neighbour_tour,
    rotations_for,
)
from auction.plugin import Allocation, AuctionContext, AuctionPlugin, BidChoice, ReceivedBid
from auction.sortie_clock import SortieClock

IMPROVE_ROUNDS = 6
PAIR_BUDGET = 40


def improve_rounds(n: int, m: int) -> int:
    """Exchange rounds at most: enough for small fleets to try most pairs (a pair per two
    drones per round), fewer for large instances, where rounds cost the most."""
    return IMPROVE_ROUNDS if n * m <= 5000 else 3


def builders(n: int, m: int) -> int:
    """How many members build a candidate in round 0 (the first ones in member order)."""
    return min(n, 4 if m <= 300 else 2)


class _State(msgspec.Struct, array_like=True, frozen=True):
    start: tuple[int, int, int]
    home: tuple[int, int, int]
    range_cm: int
    speed_mm_s: int
    committed_cm: int


class _Routes(msgspec.Struct, array_like=True, frozen=True):
    """Routes for some members: `members[i]` flies `counts[i]` waypoints, in order, taken from
    `flat` (little-endian uint16 waypoint indices)."""

    members: list[int]
    counts: list[int]
    flat: bytes


class _Opening(msgspec.Struct, array_like=True, frozen=True):
    """A member's round-0 bid: its own state, and a candidate construction if it builds one."""

    state: _State
    candidate: _Routes | None = None


def _routes_msg(routes: dict[int, Ints]) -> _Routes:
    members = sorted(routes)
    flat = np.concatenate([routes[k] for k in members] or [np.zeros(0, dtype=np.int64)])
    return _Routes(members, [len(routes[k]) for k in members], flat.astype("<u2").tobytes())


def encode_routes(routes: dict[int, Ints]) -> bytes:
    return msgspec.msgpack.encode(_routes_msg(routes))


def _unpack(msg: _Routes, m: int) -> dict[int, Ints] | None:
    if len(msg.flat) % 2:
        return None
    flat = np.frombuffer(msg.flat, dtype="<u2").astype(np.int64)
    if (len(msg.members) != len(msg.counts) or len(set(msg.members)) != len(msg.members)
            or any(c < 0 for c in msg.counts) or sum(msg.counts) != len(flat)
            or (len(flat) and int(flat.max()) >= m)):
        return None
    out, at = {}, 0
    for k, c in zip(msg.members, msg.counts, strict=True):
        out[k] = flat[at:at + c]
        at += c
    return out


def decode_routes(extra: bytes, m: int) -> dict[int, Ints] | None:
    """The routes in a bid's `extra`, or None if it is not a well-formed proposal."""
    try:
        return _unpack(msgspec.msgpack.decode(extra, type=_Routes), m)
    except msgspec.DecodeError:
        return None


class MinMaxAuction(AuctionPlugin):
    """Plugin `minmax`; see the module docstring."""

    name: ClassVar[str] = "minmax"

    def __init__(self, ctx: AuctionContext) -> None:
        super().__init__(ctx)
        self.members = ctx.members
        self.n = len(ctx.members)
        self.me = ctx.members.index(ctx.self_id) if ctx.self_id in ctx.members else -1
        self.ends = to_cm(ctx.ends_enu).reshape(-1, 2, 3)
        self.m = len(self.ends)
        self.round = 0
        self.fleet = Fleet.of(self.ends, [Drone.of(ctx.states[m]) for m in ctx.members],
                              _clocks(ctx))
        self.routes: list[Ints] = [np.zeros(0, dtype=np.int64) for _ in ctx.members]
        self.lengths: Ints = np.zeros(self.n, dtype=np.int64)
        self.left_out: Ints = np.arange(self.m, dtype=np.int64)
        self.plan: Plan | None = None
        self.history = PlanHistory(self.n)
        self._bids: list[ReceivedBid] = []
        self._done = False

    # ---- the plugin interface -------------------------------------------------------------

    def compute_bid(self, unclaimed: NDArray[np.intp], my_state: DroneState) -> BidChoice:
        if self.round == 0:
            return BidChoice(None, None, self._opening(Drone.of(my_state)))
        work = self.plan.work_of(self.me) if self.plan is not None else None
        if work is None:
            return BidChoice.decline()
        if len(work) == 2:
            a, b = work
            ra, rb = improve_pair(self.fleet, a, self.routes[a], b, self.routes[b],
                                  budget=PAIR_BUDGET)
            return BidChoice(None, None, encode_routes({a: ra, b: rb}))
        (k,) = work
        return BidChoice(None, None, encode_routes({k: improve_route(self.fleet, k,
                                                                      self.routes[k])}))

    def on_bid_received(self, bid: ReceivedBid) -> None:
        self._bids.append(bid)
        if len(self._bids) == self.n:
            bids = {b.bidder: b.extra for b in self._bids}
            self._bids = []
            self._close([bids.get(m, b"") for m in self.members])

    def check_convergence(self) -> bool:
        return self._done

    def unclaimed(self) -> NDArray[np.intp]:
        return np.sort(self.left_out).astype(np.intp)

    def my_state(self) -> DroneState:
        if self.ctx.my_state is None:
            raise RuntimeError("an observer has no state to bid from")
        return self.ctx.my_state

    def allocation(self) -> Allocation:
        return Allocation(
            routes={m: tuple(int(w) for w in self.routes[k]) for k, m in enumerate(self.members)},
            unassigned=tuple(int(w) for w in np.sort(self.left_out)),
        )

    def max_rounds(self) -> int:
        return 1 + improve_rounds(self.n, self.m) + 1

    # ---- round 0: states and candidate constructions --------------------------------------

    def _opening(self, mine: Drone) -> bytes:
        state = _State(mine.start, mine.home, mine.range_cm, mine.speed_mm_s, mine.committed_cm)
        candidate = None
        if self.me < builders(self.n, self.m):
            drones = list(self.fleet.drones)
            drones[self.me] = mine
            routes, _ = build_candidate(self.fleet.with_drones(drones), self.me)
            candidate = _routes_msg(dict(enumerate(routes)))
        return msgspec.msgpack.encode(_Opening(state, candidate))

    def _close(self, extras: list[bytes]) -> None:
        if self.round == 0:
            self._open(extras)
        else:
            self._apply(extras)
        self.round += 1
        self._next_plan()

    def _open(self, extras: list[bytes]) -> None:
        openings: list[_Opening | None] = []
        for extra in extras:
            try:
                openings.append(msgspec.msgpack.decode(extra, type=_Opening))
            except msgspec.DecodeError:
                openings.append(None)
        self.fleet = self.fleet.with_drones([
            _drone(o.state, self.fleet.drones[k].battery_pct)
            if o is not None and _sane(o.state) else self.fleet.drones[k]
            for k, o in enumerate(openings)])
        best: tuple[Score, int, list[Ints], Ints] | None = None
        for k, o in enumerate(openings[:builders(self.n, self.m)]):
            got = _unpack(o.candidate, self.m) if o is not None and o.candidate else None
            if got is None or sorted(got) != list(range(self.n)):
                continue
            routes = [got[i] for i in range(self.n)]
            flat = np.concatenate(routes) if routes else np.zeros(0, dtype=np.int64)
            lengths, fit = self.fleet.lengths_and_fit(routes)
            if not fit or len(np.unique(flat)) != len(flat):
                continue
            score = (self.m - len(flat), self.fleet.span(routes, lengths), int(lengths.sum()))
            if best is None or (score, k) < (best[0], best[1]):
                best = (score, k, routes, lengths)
        if best is None:  # no usable candidate arrived: every member builds the same one
            routes = build_candidate(self.fleet, 0)[0]
            lengths = self.fleet.lengths_and_fit(routes)[0]
        else:
            routes, lengths = best[2], best[3]
        self.routes, self.lengths = routes, lengths
        taken = np.zeros(self.m, dtype=bool)
        for r in routes:
            taken[r] = True
        self.left_out = np.flatnonzero(~taken).astype(np.int64)
        self.history.changed(range(self.n), polished=False)

    # ---- exchange rounds ------------------------------------------------------------------

    def _apply(self, extras: list[bytes]) -> None:
        fleet, plan = self.fleet, self.plan
        assert plan is not None
        for k, extra in enumerate(extras):
            work = plan.work_of(k)
            if work is None:
                continue
            got = decode_routes(extra, self.m)
            if got is None or sorted(got) != sorted(work) or not self._same_waypoints(work, got):
                self.history.failed(work)
                continue
            new = [got[i] for i in work]
            costs = [fleet.cost(i, r) for i, r in zip(work, new, strict=True)]
            if not all(c.fits(fleet.drones[i]) for i, c in zip(work, costs, strict=True)):
                self.history.failed(work)
                continue
            lengths = [c.length for c in costs]
            old = [self.routes[i] for i in work]
            if self._pair_key(work, new, lengths) < self._pair_key(work, old,
                                                                   self.lengths[list(work)]):
                for i, r, x in zip(work, new, lengths, strict=True):
                    self.routes[i] = r
                    self.lengths[i] = x
                self.history.changed(work, polished=True)
            else:
                self.history.failed(work)

    def _same_waypoints(self, work: tuple[int, ...], got: dict[int, Ints]) -> bool:
        old = np.sort(np.concatenate([self.routes[i] for i in work]))
        new = np.sort(np.concatenate([got[i] for i in work]))
        return len(old) == len(new) and bool((old == new).all()) and len(np.unique(new)) == len(
            new)

    def _pair_key(self, work: tuple[int, ...], routes: Sequence[Ints],
                  lengths: Sequence[int] | Ints) -> tuple[int, ...]:
        """(the longer time, the total length) of these routes of members `work`; with
        sorties (the fleet's makespan with them, the crews' queue included; the longer of
        their sorties' times; the total length)."""
        if self.fleet.clocks is None:
            return pair_key([self.fleet.drones[i] for i in work], lengths)
        fleet_routes = list(self.routes)
        for i, r in zip(work, routes, strict=True):
            fleet_routes[i] = r
        mission = self.fleet.span(fleet_routes, self.lengths)
        span = max(self.fleet.route_ticks(i, r) for i, r in zip(work, routes, strict=True))
        return mission, span, sum(int(x) for x in lengths)

    def _next_plan(self) -> None:
        plan = plan_round(self.fleet, self.routes, self.lengths, self.history)
        if plan.empty or self.round > improve_rounds(self.n, self.m):
            self.routes = settle_idle(self.fleet, self.routes, self.lengths)
            if len(self.left_out):  # routes changed since: what fits now goes in
                self.routes, self.left_out = insert_left_out(self.fleet, self.routes,
                                                             self.left_out)
            self.routes = relieve_swaps(self.fleet, self.routes)
            self.lengths = self.fleet.lengths_and_fit(self.routes)[0]
            self.plan = None
            self._done = True
        else:
            self.plan = plan


def _drone(s: _State, battery_pct: float) -> Drone:
    return Drone(s.start, s.home, s.range_cm, s.speed_mm_s, s.committed_cm, battery_pct)


def _clocks(ctx: AuctionContext) -> list[SortieClock] | None:
    """Each member's sortie clock when the auction prices sorties (its passes at the speed
    it states), else None."""
    if ctx.sorties is None:
        return None
    return [SortieClock(ctx.sorties, ctx.states[m].speed_m_s) for m in ctx.members]


def _sane(s: _State) -> bool:
    return s.speed_mm_s >= 1 and s.range_cm >= 0 and s.committed_cm >= 0 and all(
        abs(v) < 5 * 10**8 for v in (*s.start, *s.home))


def build_candidate(fleet: Fleet, variant: int) -> tuple[list[Ints], Ints]:
    """Candidate construction number `variant` (tours from different first points): routes in
    member order and the waypoints left out."""
    nodes, unreachable = reachable(fleet)
    if not len(nodes):
        return [np.zeros(0, dtype=np.int64) for _ in fleet.drones], unreachable
    tour = nearest_neighbour_tour(fleet, nodes, first_point(fleet, nodes, variant))
    split = cut_tour(fleet, tour, rotations_for(fleet, tour))
    routes, out = insert_left_out(fleet, list(split.routes), split.left_out)
    return routes, np.sort(np.concatenate([unreachable, out]))


def reachable(fleet: Fleet) -> tuple[Ints, Ints]:
    """(waypoints some drone can fly to, do and fly home from with its reserve, the others)."""
    m = len(fleet.points)
    if not m or not fleet.drones:
        return np.arange(m, dtype=np.int64), np.zeros(0, dtype=np.int64)
    out_leg, left = fleet.entering(fleet.starts)
    exits = fleet.ends[np.arange(m)[None, :], left]
    back = distances(fleet.homes[:, None, :], exits)
    limit = np.array([d.range_cm for d in fleet.drones], dtype=np.int64)[:, None]
    ok = ((out_leg + fleet.own[None, :] + back) <= limit).any(axis=0)
    return np.flatnonzero(ok).astype(np.int64), np.flatnonzero(~ok).astype(np.int64)


def first_point(fleet: Fleet, nodes: Ints, variant: int) -> Ints:
    """Where candidate `variant`'s tour begins: 0 the first drone's start, 1 the waypoint
    farthest from it, then the starts of other drones spread over the member order."""
    starts = fleet.starts
    if variant == 1 and len(nodes):
        far = int(distances(fleet.points[nodes], starts[0]).argmax())
        return np.asarray(fleet.points[nodes[far]], dtype=np.int64)
    at = 0 if variant <= 1 else (variant * len(starts)) // 4 % len(starts)
    return np.asarray(starts[at], dtype=np.int64)
