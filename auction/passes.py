"""Passes: work units with two ends, flown end to end in either direction, and the one rule that
decides the direction.

A pass is a straight stretch of a flight line (a `Waypoint` with an `end`); a point is a pass of
length zero. The direction rule: a drone enters each item of its route by the end nearer (in
whole centimetres) to where it is after the previous item (its start, for the first item), the
first end (the waypoint's own position) on a tie, and leaves by the other end. `entry_ends` is
that rule; every route cost the auction computes follows it (`walk`, `Cascade`), and so does
`pass_directions`, which tells the executor which way to fly each pass of its route.

Integers throughout (whole centimetres, exactly rounded distances), so members on different
CPUs take the same decisions (`auction.exact`).

The legs of a sequence of K items are a (K, 2, 2) array: `legs[p, s, f]` is the distance from
where the drone is when it leaves item p-1 by its end s to end f of item p (row 0: from the
start, both rows alike). Directions cascade along a sequence: which end item p is left by
depends on the end item p-1 was left by, through one of four maps of {0, 1}: reset to a fixed
end (after a point, or when one end of p is nearer either way), keep, or swap (parallel lines
flown in a serpentine). `Cascade` resolves those maps with prefix sums, so the cost of flying
any stretch of a fixed sequence from any end is a few vectorised lookups.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from auction.exact import Ints, distances, to_cm
from auction.geo import LocalFrame, path_length
from auction.model import Waypoint

FIRST, SECOND = 0, 1


def entry_ends(to_first: Ints | int, to_second: Ints | int) -> Ints:
    """The direction rule: the end an item is entered by, given the distances (cm) to its first
    and second end: SECOND where it is strictly nearer, else FIRST (vectorised)."""
    return np.asarray(np.asarray(to_second) < np.asarray(to_first), dtype=np.int64)


def as_ends(targets: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rows of (first end, second end): `targets` as given if (K, 2, 3), points doubled if
    (K, 3)."""
    arr = np.asarray(targets, dtype=np.float64)
    if arr.ndim == 2:
        return np.stack([arr, arr], axis=1)
    return arr


def stack_ends(first: NDArray[np.float64],
               second: NDArray[np.float64] | None) -> NDArray[np.float64]:
    """Rows of (first end, second end) from each item's position and its pass's other end
    (None: every item is a point)."""
    return np.stack([first, first if second is None else second], axis=1).reshape(-1, 2, 3)


def pass_lengths(ends_cm: Ints) -> Ints:
    """Each item's own length (cm): 0 for a point."""
    return distances(ends_cm[:, 0], ends_cm[:, 1])


def sequence_legs(ends_cm: Ints, start_cm: Ints | None = None) -> Ints:
    """The legs (K, 2, 2) of items `ends_cm` (K, 2, 3) flown in order from `start_cm` (row 0
    is zeros without a start: then only stretches after item 0 mean anything)."""
    k = len(ends_cm)
    if k == 0:
        return np.zeros((0, 2, 2), dtype=np.int64)
    prev = np.empty((k, 2, 3), dtype=np.int64)
    prev[0] = np.zeros(3, dtype=np.int64) if start_cm is None else np.asarray(start_cm)
    prev[1:] = ends_cm[:-1]
    legs = distances(prev[:, :, None, :], ends_cm[:, None, :, :])
    if start_cm is None:
        legs[0] = 0
    return legs


def matrix_legs(d: Ints, start: int, first: Ints, second: Ints) -> Ints:
    """The legs of items whose ends are nodes `first[p]`, `second[p]` of distance matrix `d`,
    flown in order from node `start`."""
    k = len(first)
    cur = np.stack([first, second], axis=1)
    prev = np.empty((k, 2), dtype=np.int64)
    prev[0] = start
    prev[1:] = cur[:-1]
    return np.asarray(d[prev[:, :, None], cur[:, None, :]], dtype=np.int64)


def _directions(legs: Ints) -> tuple[Ints, Ints, Ints, Ints]:
    """For a sequence's legs: (entry end of item p if item p-1 was left by end s, where the
    map from p-1 to p resets, prefix parity of swaps, the end each item is left by when the
    sequence is flown from its start)."""
    k = len(legs)
    idx = np.arange(k)
    choice = entry_ends(legs[:, :, 0], legs[:, :, 1])
    leave = 1 - choice
    reset = leave[:, 0] == leave[:, 1]
    if k:
        reset[0] = True  # row 0 is from the start: nothing before it to depend on
    swap = (leave[:, 0] == SECOND) & ~reset
    parity = np.asarray(np.cumsum(swap) & 1, dtype=np.int64)
    last = np.maximum.accumulate(np.where(reset, idx, 0)) if k else idx
    exits = np.asarray(leave[last, 0] ^ parity ^ parity[last], dtype=np.int64)
    return choice, reset, parity, exits


class Cascade:
    """How directions and costs follow from the rule along one fixed sequence (see the module
    docstring). The canonical walk is the sequence flown from its start; `stretch` gives the
    cost of any part of it entered from any end."""

    def __init__(self, legs: Ints, lengths: Ints) -> None:
        k = len(legs)
        self.size = k
        idx = np.arange(k)
        self.choice, reset, self.parity, self.exits = _directions(legs)
        before = np.concatenate([[FIRST], self.exits[:-1]]).astype(np.int64) if k else idx
        self.entries = self.choice[idx, before]
        self.legs = legs[idx, before, self.entries]
        self.canon = np.cumsum(self.legs + lengths)
        par_before = np.concatenate([[0], self.parity[:-1]]).astype(np.int64) if k else idx
        tracks = np.zeros((2, k), dtype=np.int64)
        for z in (0, 1):
            s = z ^ par_before
            cost = legs[idx, s, self.choice[idx, s]] + lengths
            if k:
                cost[0] = 0
            tracks[z] = np.cumsum(cost)
        self.tracks = tracks
        after = np.minimum.accumulate(np.where(reset, idx, k)[::-1])[::-1] if k else idx
        self.next_reset = np.append(after[1:], k).astype(np.int64) if k else idx

    @property
    def length(self) -> int:
        """Cost (cm) of the canonical walk: every leg and every item's own length."""
        return int(self.canon[-1]) if self.size else 0

    @property
    def exit_end(self) -> int:
        """The end the canonical walk leaves its last item by."""
        return int(self.exits[-1]) if self.size else FIRST

    def stretch(self, a: Ints | int, left_by: Ints | int,
                b: Ints | int) -> tuple[Ints, Ints]:
        """(cost of items a+1..b, end b is left by) when item a was left by end `left_by`,
        for b >= a (vectorised, broadcasting)."""
        a, left_by, b = (np.asarray(x, dtype=np.int64) for x in (a, left_by, b))
        z = left_by ^ self.parity[a]
        reset = self.next_reset[a]
        joined = b > reset
        cost = (self.tracks[z, np.minimum(b, reset)] - self.tracks[z, a]
                + np.where(joined, self.canon[b] - self.canon[np.minimum(reset, b)], 0))
        end = np.where(b >= reset, self.exits[b], z ^ self.parity[b])
        return np.asarray(cost, dtype=np.int64), np.asarray(end, dtype=np.int64)


@dataclass(frozen=True)
class Walk:
    """A sequence flown by the rule: each item's entry end and approach leg (cm), the total
    (legs and the items' own lengths, cm) and the end the last item is left by."""

    entries: Ints
    legs: Ints
    length: int
    exit_end: int


def walk(legs: Ints, lengths: Ints) -> Walk:
    """Fly items with these legs and own lengths (cm) by the direction rule."""
    if not len(legs):
        return Walk(np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), 0, FIRST)
    if (legs[:, 0, :] == legs[:, 1, :]).all():  # no pass before any item: nothing cascades
        entries = entry_ends(legs[:, 0, 0], legs[:, 0, 1])
        chosen = np.where(entries == SECOND, legs[:, 0, 1], legs[:, 0, 0])
        return Walk(entries, chosen, int(chosen.sum() + lengths.sum()), int(1 - entries[-1]))
    choice, _, _, exits = _directions(legs)
    idx = np.arange(len(legs))
    before = np.concatenate([[FIRST], exits[:-1]])
    entries = choice[idx, before]
    chosen = legs[idx, before, entries]
    return Walk(entries, chosen, int(chosen.sum() + lengths.sum()), int(exits[-1]))


def route_walk(start_cm: Ints, ends_cm: Ints, lengths_cm: Ints | None = None) -> Walk:
    """Items `ends_cm` (K, 2, 3, cm) flown in order from `start_cm` by the direction rule."""
    lengths = pass_lengths(ends_cm) if lengths_cm is None else lengths_cm
    return walk(sequence_legs(ends_cm, start_cm), lengths)


def _enu(frame: LocalFrame, start: tuple[float, float, float],
         route: Sequence[Waypoint]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """`start` and the ends (K, 2, 3) of `route` in ENU metres of `frame` (one conversion:
    the start, every item's position, then the passes' ends)."""
    passes = [w for w in route if w.end is not None]
    lat = [start[0], *(w.lat for w in route), *(w.end_position[0] for w in passes)]
    lon = [start[1], *(w.lon for w in route), *(w.end_position[1] for w in passes)]
    alt = [start[2], *(w.alt_m for w in route), *(w.end_position[2] for w in passes)]
    enu = frame.to_enu(lat, lon, alt)
    k = len(route)
    ends = np.stack([enu[1:k + 1], enu[1:k + 1]], axis=1)
    at = k + 1
    for i, w in enumerate(route):
        if w.end is not None:
            ends[i, SECOND] = enu[at]
            at += 1
    return enu[0], ends


def pass_directions(start: tuple[float, float, float], route: Sequence[Waypoint],
                    origin: tuple[float, float, float] | None = None) -> list[bool]:
    """Which way to fly each item of `route` from `start` (lat, lon, alt_m): True where it is
    entered by its `end` and flown back to its own position. Decided in whole centimetres of
    the ENU frame at `origin` (default: `start`); another frame can only decide otherwise where
    both ends are equally near to within a centimetre."""
    if not route:
        return []
    begin, ends = _enu(LocalFrame(*(origin or start)), start, route)
    got = route_walk(to_cm(begin), to_cm(ends))
    return [bool(e == SECOND) for e in got.entries]


def flown_path(frame: LocalFrame, start: tuple[float, float, float],
               route: Sequence[Waypoint]) -> NDArray[np.float64]:
    """ENU metres (in `frame`) of the points a drone flies through on `route` from `start`:
    the start, then each item's entry end and, for a pass, its exit end."""
    begin, ends = _enu(frame, start, route)
    if not route:
        return begin[None, :]
    got = route_walk(to_cm(begin), to_cm(ends))
    rows = [begin]
    for k, e in enumerate(got.entries):
        rows.append(ends[k, e])
        if route[k].end is not None:
            rows.append(ends[k, 1 - e])
    return np.asarray(rows, dtype=np.float64)


def route_length_m(frame: LocalFrame, start: tuple[float, float, float],
                   route: Sequence[Waypoint]) -> float:
    """Metres flown on `route` from `start` (no return): legs and passes."""
    return path_length(flown_path(frame, start, route))
