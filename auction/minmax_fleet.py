"""The makespan allocator's view of one auction: waypoints and members in whole centimetres,
each member's speed, energy range and committed work, and what a set of routes scores.

A drone's *time* is (committed + route length) / speed in integer ticks of 10 µs; the
makespan is the largest time. A route *fits* when its length plus the way home from its end
stays within the drone's range (battery above the reserve, at cruise speed). Everything is
integer arithmetic, so every drone scores a set of routes identically.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from auction.costs import DroneState
from auction.routes import CM_PER_M, Ints, distances, to_cm

TICKS_PER_S = 100_000
MM_PER_M = 1000


@dataclass(frozen=True)
class Drone:
    """One member in integers: start and home (cm), range (cm of route plus the way home),
    speed (mm/s) and committed distance (cm flown before this auction's route begins)."""

    start: tuple[int, int, int]
    home: tuple[int, int, int]
    range_cm: int
    speed_mm_s: int
    committed_cm: int = 0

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
        )

    def ticks(self, length_cm: Ints | int) -> Ints:
        """Time to fly `length_cm` after the committed work, in ticks (vectorised)."""
        scale = TICKS_PER_S * MM_PER_M // CM_PER_M
        return np.asarray((np.asarray(length_cm, dtype=np.int64) + self.committed_cm) * scale
                          // self.speed_mm_s, dtype=np.int64)


@dataclass(frozen=True)
class Fleet:
    """Waypoints (`points[i]` = waypoint index i, cm) and the members, in member order."""

    points: Ints
    drones: tuple[Drone, ...]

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

    def length(self, k: int, route: Sequence[int] | Ints) -> int:
        """Route length of member k from its start through `route` (waypoint indices)."""
        r = np.asarray(route, dtype=np.int64)
        if len(r) == 0:
            return 0
        pts = np.vstack([np.asarray(self.drones[k].start, dtype=np.int64)[None, :],
                         self.points[r]])
        return int(distances(pts[:-1], pts[1:]).sum())

    def lengths_and_fit(self, routes: Sequence[Ints]) -> tuple[Ints, bool]:
        """Every route's length (cm), and whether every drone can fly its route and get home
        (one vectorised pass)."""
        n = len(routes)
        counts = np.array([len(r) for r in routes], dtype=np.int64)
        if n == 0 or not counts.any():
            return np.zeros(n, dtype=np.int64), True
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

    def fits(self, k: int, route: Sequence[int] | Ints, length: int) -> bool:
        """Whether member k can fly `route` (`length` cm) and still get home with its reserve."""
        r = np.asarray(route, dtype=np.int64)
        if len(r) == 0:
            return True
        drone = self.drones[k]
        back = distances(self.points[r[-1]], np.asarray(drone.home, dtype=np.int64))
        return bool(length + int(back) <= drone.range_cm)

    def score(self, routes: Sequence[Ints], unassigned: int = 0) -> Score:
        """(waypoints left out, makespan ticks, total cm): lower is better, in this order."""
        lengths = [self.length(k, r) for k, r in enumerate(routes)]
        span = max((int(self.drones[k].ticks(x)) for k, x in enumerate(lengths)), default=0)
        return (unassigned, span, sum(lengths))


Score = tuple[int, int, int]



def pair_key(drones: Sequence[Drone], lengths: Sequence[int] | Ints) -> tuple[int, int]:
    """What a pair exchange lowers, lexicographically: (the longer time, the total length).
    The proposer searches with it and every member checks the result with it."""
    span = max(int(d.ticks(int(x))) for d, x in zip(drones, lengths, strict=True))
    return span, sum(int(x) for x in lengths)
