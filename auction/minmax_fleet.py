"""The makespan allocator's view of one auction: work items and members in whole centimetres,
each member's speed, energy range and committed work, and what a set of routes scores.

An item is a point or a pass: `ends[i]` holds its two ends (alike for a point) and `own[i]`
its length. A route is flown by the direction rule (`auction.passes`); its *length* counts
every leg and every pass, and `Fleet.cost` is the one place a route is evaluated. A drone's
*time* is (committed + route length) / speed in integer ticks of 10 µs; the makespan is the
largest time. A route *fits* when its length plus the way home from where it ends stays within
the drone's range (battery above the reserve, at cruise speed). Everything is integer
arithmetic, so every drone scores a set of routes identically.

`RouteView` prices one more or one less item anywhere in a route exactly (the directions after
the change follow the rule). A stop at home between sorties fits the same mould: it is a point
at the drone's home (a point resets the directions after it), so inserting one is an insertion.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from auction.costs import DroneState
from auction.crews import sites_of_homes
from auction.exact import CM_PER_M, Ints, distances, matrix_with_end, to_cm
from auction.passes import (
    SECOND,
    Cascade,
    Walk,
    entry_ends,
    pass_lengths,
    route_walk,
    sequence_legs,
)
from auction.routes import Graph
from auction.sortie_clock import TICKS_PER_S, SortieClock

MM_PER_M = 1000


@dataclass(frozen=True)
class Drone:
    """One member in integers: start and home (cm), range (cm of route plus the way home),
    speed (mm/s) and committed distance (cm flown before this auction's route begins); with
    sorties, the battery it states (its first sortie's)."""

    start: tuple[int, int, int]
    home: tuple[int, int, int]
    range_cm: int
    speed_mm_s: int
    committed_cm: int = 0
    battery_pct: float = 100.0

    @classmethod
    def of(cls, state: DroneState) -> Drone:
        start = to_cm(np.asarray(state.position))
        home = to_cm(np.asarray(state.home))
        return cls(
            start=(int(start[0]), int(start[1]), int(start[2])),
            home=(int(home[0]), int(home[1]), int(home[2])),
            range_cm=int(min(state.range_m, 1e9) * CM_PER_M),
            speed_mm_s=max(1, round(state.speed_m_s * MM_PER_M)),
            committed_cm=round(max(0.0, state.committed_m) * CM_PER_M),
            battery_pct=state.battery_pct,
        )

    def ticks(self, length_cm: Ints | int) -> Ints:
        """Time to fly `length_cm` after the committed work, in ticks (vectorised)."""
        scale = TICKS_PER_S * MM_PER_M // CM_PER_M
        return np.asarray((np.asarray(length_cm, dtype=np.int64) + self.committed_cm) * scale
                          // self.speed_mm_s, dtype=np.int64)


@dataclass(frozen=True)
class RouteCost:
    """A route flown by the rule: its length (cm, from the start, every leg and pass) and the
    leg home from where it ends (0 for an empty route)."""

    length: int
    home_leg: int
    empty: bool

    def fits(self, drone: Drone) -> bool:
        return self.empty or self.length + self.home_leg <= drone.range_cm


@dataclass(frozen=True)
class Fleet:
    """Items (`ends[i]`: the two ends of item i, cm) and the members, in member order; with
    `clocks` (battery swaps) each member's route is timed as flown in sorties."""

    ends: Ints
    drones: tuple[Drone, ...]
    clocks: tuple[SortieClock, ...] | None = None
    _flown: dict[tuple[int, bytes], tuple[tuple[int, int], ...]] = field(
        default_factory=dict, compare=False, repr=False)

    @classmethod
    def of(cls, ends_cm: Ints, drones: Sequence[Drone],
           clocks: Sequence[SortieClock] | None = None) -> Fleet:
        return cls(np.asarray(ends_cm, dtype=np.int64).reshape(-1, 2, 3), tuple(drones),
                   None if clocks is None else tuple(clocks))

    def with_drones(self, drones: Sequence[Drone]) -> Fleet:
        """The same items and clocks, these members."""
        return Fleet(self.ends, tuple(drones), self.clocks)

    def route_ticks(self, k: int, route: Sequence[int] | Ints) -> int:
        """Member k's time for `route` (ticks): its length at its speed, or with sorties the
        time of its sorties (`auction.sortie_clock`), after its committed work."""
        drone = self.drones[k]
        if self.clocks is None:
            return int(drone.ticks(self.length(k, route)))
        flights = self.flights(k, route)
        return (int(drone.ticks(0)) + sum(flights)
                + self.clocks[k].turnaround * max(0, len(flights) - 1))

    def flights(self, k: int, route: Sequence[int] | Ints) -> tuple[int, ...]:
        """With sorties: member k's sorties flying `route`, ticks each."""
        return tuple(t for t, _ in self.sorties(k, route))

    def sorties(self, k: int, route: Sequence[int] | Ints) -> tuple[tuple[int, int], ...]:
        """With sorties: member k's sorties flying `route`: (ticks, items) each."""
        assert self.clocks is not None
        r = np.asarray(route, dtype=np.int64)
        key = (k, r.tobytes())
        got = self._flown.get(key)
        if got is None:  # routes are priced again and again as the rounds compare them
            drone = self.drones[k]
            got = self.clocks[k].flights(
                np.asarray(drone.start, dtype=np.int64), np.asarray(drone.home, dtype=np.int64),
                drone.battery_pct, self.ends[r], self.own[r])
            self._flown[key] = got
        return got

    def span(self, routes: Sequence[Ints], lengths: Ints) -> int:
        """The makespan (ticks) of `routes` of lengths `lengths`: the longest time, or with
        sorties the last landing with the landings queued for each site's crews."""
        if self.clocks is None:
            return int(self.ticks(lengths).max(initial=0))
        offsets = [int(d.ticks(0)) for d in self.drones]
        return self.clocks[0].mission_ticks([self.flights(k, r) for k, r in enumerate(routes)],
                                            offsets, self.sites) if self.drones else 0

    @cached_property
    def sites(self) -> list[int]:
        """Each member's launch site, from the homes the members state (`auction.crews`):
        the drones of a site queue for its crews."""
        return sites_of_homes(self.homes)

    def times(self, routes: Sequence[Ints], lengths: Ints) -> Ints:
        """Every member's time (ticks) for its route of length `lengths[k]`."""
        if self.clocks is None:
            return self.ticks(lengths)
        return np.array([self.route_ticks(k, r) for k, r in enumerate(routes)],
                        dtype=np.int64)

    @cached_property
    def points(self) -> Ints:
        """Every item's first end (a point's position)."""
        return np.ascontiguousarray(self.ends[:, 0])

    @cached_property
    def own(self) -> Ints:
        """Every item's own length (cm): 0 for a point."""
        return pass_lengths(self.ends)

    @cached_property
    def plain(self) -> bool:
        """Whether every item is a point (then nothing about directions needs deciding)."""
        return bool((self.ends[:, 0] == self.ends[:, 1]).all())

    @property
    def starts(self) -> Ints:
        return np.array([d.start for d in self.drones], dtype=np.int64).reshape(-1, 3)

    @property
    def homes(self) -> Ints:
        return np.array([d.home for d in self.drones], dtype=np.int64).reshape(-1, 3)

    def ticks(self, lengths: Ints) -> Ints:
        """Every member's time for its route length `lengths[..., k]` (vectorised)."""
        committed = np.array([d.committed_cm for d in self.drones], dtype=np.int64)
        speed = np.array([d.speed_mm_s for d in self.drones], dtype=np.int64)
        scale = TICKS_PER_S * MM_PER_M // CM_PER_M
        return np.asarray((np.asarray(lengths, dtype=np.int64) + committed) * scale // speed,
                          dtype=np.int64)

    # ---- entering items from a position (the direction rule, vectorised) --------------------

    def entering(self, origins: Ints, items: Ints | None = None) -> tuple[Ints, Ints]:
        """(leg cm, end left by) for a drone at each of `origins` (P, 3) taking each of `items`
        (default: all) first: (P, K) arrays."""
        ends = self.ends if items is None else self.ends[items]
        legs = distances(np.asarray(origins)[:, None, None, :], ends[None, :, :, :])
        entry = entry_ends(legs[..., 0], legs[..., 1])
        return np.where(entry == SECOND, legs[..., 1], legs[..., 0]), 1 - entry

    def home_legs(self, k: int) -> Ints:
        """(M, 2): distance from each end of every item to member k's home."""
        return distances(self.ends, np.asarray(self.drones[k].home, dtype=np.int64))

    # ---- evaluating routes --------------------------------------------------------------------

    def walk(self, k: int, route: Sequence[int] | Ints) -> Walk:
        """Member k's route flown by the direction rule from its start."""
        r = np.asarray(route, dtype=np.int64)
        return route_walk(np.asarray(self.drones[k].start, dtype=np.int64), self.ends[r],
                          self.own[r])

    def cost(self, k: int, route: Sequence[int] | Ints) -> RouteCost:
        """Member k's route: length and the leg home from where it ends."""
        r = np.asarray(route, dtype=np.int64)
        if len(r) == 0:
            return RouteCost(0, 0, True)
        home = np.asarray(self.drones[k].home, dtype=np.int64)
        if self.plain:
            length = self.length(k, r)
            return RouteCost(length, int(distances(self.points[r[-1]], home)), False)
        w = self.walk(k, r)
        return RouteCost(w.length, int(distances(self.ends[r[-1], w.exit_end], home)), False)

    def length(self, k: int, route: Sequence[int] | Ints) -> int:
        """Route length of member k from its start through `route` (waypoint indices)."""
        r = np.asarray(route, dtype=np.int64)
        if len(r) == 0:
            return 0
        if not self.plain:
            return self.walk(k, r).length
        pts = np.vstack([np.asarray(self.drones[k].start, dtype=np.int64)[None, :],
                         self.points[r]])
        return int(distances(pts[:-1], pts[1:]).sum())

    def view(self, k: int, route: Ints) -> RouteView:
        """Member k's route prepared for pricing one item more or less anywhere in it."""
        return RouteView(self, k, np.asarray(route, dtype=np.int64))

    def lengths_and_fit(self, routes: Sequence[Ints]) -> tuple[Ints, bool]:
        """Every route's length (cm), and whether every drone can fly its route and get home
        (one vectorised pass for point plans)."""
        n = len(routes)
        counts = np.array([len(r) for r in routes], dtype=np.int64)
        if n == 0 or not counts.any():
            return np.zeros(n, dtype=np.int64), True
        if not self.plain:
            costs = [self.cost(k, r) for k, r in enumerate(routes)]
            return (np.array([c.length for c in costs], dtype=np.int64),
                    all(c.fits(d) for c, d in zip(costs, self.drones, strict=True)))
        busy = np.flatnonzero(counts)
        seq = np.vstack([np.vstack([np.asarray(self.drones[k].start, dtype=np.int64)[None, :],
                                    self.points[routes[int(k)]]]) for k in busy])
        legs = distances(seq[:-1], seq[1:])
        firsts = np.concatenate([[0], np.cumsum(counts[busy] + 1)[:-1]])
        out = np.zeros(n, dtype=np.int64)
        # legs inside block b are legs[firsts[b] : firsts[b] + counts[b]]
        sums = np.add.reduceat(np.append(legs, 0), firsts)
        # reduceat over a block's legs also adds the leg into the next block's start: remove it
        cross = np.append(legs, 0)[firsts[1:] - 1] if len(firsts) > 1 else np.zeros(0, np.int64)
        sums[:-1] -= cross
        out[busy] = sums
        lasts = np.array([routes[int(k)][-1] for k in busy], dtype=np.int64)
        back = distances(self.points[lasts], self.homes[busy])
        ranges = np.array([self.drones[int(k)].range_cm for k in busy], dtype=np.int64)
        return out, bool((out[busy] + back <= ranges).all())

    def score(self, routes: Sequence[Ints], unassigned: int = 0) -> Score:
        """(waypoints left out, makespan ticks, total cm): lower is better, in this order."""
        lengths = [self.length(k, r) for k, r in enumerate(routes)]
        if self.clocks is None:
            span = max((int(self.drones[k].ticks(x)) for k, x in enumerate(lengths)), default=0)
        else:
            span = self.span(routes, np.asarray(lengths, dtype=np.int64))
        return (unassigned, span, sum(lengths))

    # ---- local search graphs ------------------------------------------------------------------

    def graph(self, fixed: Ints, items: Ints) -> tuple[Graph, Ints]:
        """A search graph over `fixed` points (nodes 0..F-1: starts, homes) and `items` (their
        first ends next, then the other ends of the passes among them); and each item's node."""
        items = np.asarray(items, dtype=np.int64)
        f, k = len(fixed), len(items)
        passes = np.flatnonzero((self.ends[items, 0] != self.ends[items, 1]).any(axis=1))
        pts = np.vstack([np.asarray(fixed, dtype=np.int64).reshape(-1, 3),
                         self.ends[items, 0], self.ends[items[passes], 1]])
        size = len(pts)
        other = np.arange(size, dtype=np.int64)
        other[f + passes] = f + k + np.arange(len(passes))
        other[f + k:] = f + passes
        own = np.zeros(size, dtype=np.int64)
        own[f:f + k] = self.own[items]
        own[f + k:] = self.own[items[passes]]
        return Graph(matrix_with_end(pts), other, own), f + np.arange(k, dtype=np.int64)


Score = tuple[int, int, int]


class RouteView:
    """One member's route flown by the direction rule from its start, with what it costs to
    insert an item at any position or to remove any one item (exact: the directions of the
    items after the change follow the rule from where the drone then is)."""

    def __init__(self, fleet: Fleet, k: int, route: Ints) -> None:
        self.fleet, self.k, self.route = fleet, k, route
        drone = fleet.drones[k]
        start = np.asarray(drone.start, dtype=np.int64)
        self.home = np.asarray(drone.home, dtype=np.int64)
        ends = fleet.ends[route]
        n = len(route)
        c = Cascade(sequence_legs(ends, start), fleet.own[route])
        # where the drone is before each position: the start, then each item's exit end
        self.after = np.vstack([start[None, :], ends[np.arange(n), c.exits]])
        self.prefix = np.concatenate([[0], c.canon]).astype(np.int64)
        # [s, i]: cost of the items after i, and the end the last is left by, if i is left by s
        self.rest = np.zeros((2, n), dtype=np.int64)
        self.rest_end = np.zeros((2, n), dtype=np.int64)
        if n:
            for end in (0, 1):
                self.rest[end], self.rest_end[end] = c.stretch(np.arange(n), end, n - 1)
        self.last_home = (distances(fleet.ends[route[-1]], self.home) if n
                          else np.zeros(2, dtype=np.int64))

    def _joined(self, origins: Ints, at: Ints) -> tuple[Ints, Ints]:
        """(cost of items at.. to the end, leg home) for a drone arriving at item `at[i]` from
        `origins[i, ...]` (origins may have more axes after the first: (len(at), ..., 3))."""
        fleet, items = self.fleet, self.route[at]
        extra = (1,) * (origins.ndim - 2)
        ends = fleet.ends[items].reshape(len(at), *extra, 2, 3)
        to_next = distances(origins[..., None, :], ends)
        entry = entry_ends(to_next[..., 0], to_next[..., 1])
        left = 1 - entry
        pos = np.asarray(at).reshape(len(at), *extra)
        leg = np.where(entry == SECOND, to_next[..., 1], to_next[..., 0])
        cost = leg + fleet.own[items].reshape(len(at), *extra) + self.rest[left, pos]
        return cost, self.last_home[self.rest_end[left, pos]]

    def insertions(self, at: Ints, items: Ints) -> tuple[Ints, Ints]:
        """(length, leg home) of the route with `items[j]` inserted at position `at[j]`
        (np.insert's index), for each pair j."""
        fleet, n = self.fleet, len(self.route)
        at, items = np.asarray(at, dtype=np.int64), np.asarray(items, dtype=np.int64)
        ends = fleet.ends[items]
        to_item = distances(self.after[at][:, None, :], ends)
        entry = entry_ends(to_item[:, 0], to_item[:, 1])
        pick = np.arange(len(at))
        exit_ = ends[pick, 1 - entry]
        length = self.prefix[at] + to_item[pick, entry] + fleet.own[items]
        home_leg = distances(exit_, self.home)
        inner = np.flatnonzero(at < n)
        if len(inner):
            rest, home = self._joined(exit_[inner], at[inner])
            length[inner] += rest
            home_leg[inner] = home
        return np.asarray(length, dtype=np.int64), np.asarray(home_leg, dtype=np.int64)

    def insertion_floor(self) -> Ints:
        """(len(route) + 1,): a lower bound of length + leg home with an item inserted at each
        position, less the item's own length and the leg to it (and, at the end, the leg home
        from it): what the route costs whichever way the items after it turn."""
        n = len(self.route)
        floor = self.prefix.copy()
        if n:
            floor[:-1] += (self.fleet.own[self.route] + self.rest.min(axis=0)
                           + int(self.last_home.min()))
        return floor

    def removals(self) -> tuple[Ints, Ints]:
        """(length, leg home) of the route without its item at each position."""
        n = len(self.route)
        length = self.prefix[:-1].copy()
        home_leg = distances(self.after[:-1], self.home)
        if n > 1:
            rest, home = self._joined(self.after[:-2], np.arange(1, n))
            length[:-1] += rest
            home_leg[:-1] = home
        return np.asarray(length, dtype=np.int64), np.asarray(home_leg, dtype=np.int64)


def pair_key(drones: Sequence[Drone], lengths: Sequence[int] | Ints) -> tuple[int, int]:
    """What a pair exchange lowers, lexicographically: (the longer time, the total length).
    The proposer searches with it and every member checks the result with it."""
    span = max(int(d.ticks(int(x))) for d, x in zip(drones, lengths, strict=True))
    return span, sum(int(x) for x in lengths)
