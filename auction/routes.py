"""The moves a drone applies to its own route (2-opt, Or-opt), over a small search graph.

A graph's nodes are the ends of the items in play: a drone's start and home and every point
are one node each, a pass is two nodes (`other` pairs them, `own` is its length), and the
matrix's last index is a virtual END at zero distance from everything, so an open route is a
path from its start to END and the classic closed-path moves apply. A path lists one node per
item (a pass by its first end); which end each pass is entered by follows from the direction
rule (`Graph.state`, through `auction.passes`).

Moves are ranked in bulk with the ends the route enters and leaves each item by now (a
reversed stretch is flown the other way round); for points that ranking is exact. The chosen
move is then flown by the rule and kept only if the route is really shorter and still fits,
so the search never gets worse and ends.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from auction.exact import Ints, path_length
from auction.passes import SECOND, matrix_legs, walk

MAX_PASSES = 400
FALLBACKS = 8  # candidates of a move family tried, best first, before giving up on it


@dataclass(frozen=True)
class PathState:
    """A path flown by the rule: its length (cm), the node each position is entered and left
    by (position 0, the start, is both), and the node it ends at."""

    length: int
    ins: Ints
    outs: Ints

    @property
    def exit_node(self) -> int:
        return int(self.outs[-1])


@dataclass(frozen=True)
class Graph:
    """Search nodes: distances `d` (END last), the node at the other end of each node's item
    (itself for a start, a home or a point) and each node's item length."""

    d: Ints
    other: Ints
    own: Ints

    @cached_property
    def plain(self) -> bool:
        """No passes: every route is a plain path through its nodes."""
        return bool((self.other == np.arange(len(self.other))).all())

    @property
    def end(self) -> int:
        return len(self.d) - 1

    def state(self, path: Ints) -> PathState:
        """`path` (start first) flown by the direction rule."""
        if self.plain or len(path) < 2:
            return PathState(path_length(self.d, path), path, path)
        items = path[1:]
        got = walk(matrix_legs(self.d, int(path[0]), items, self.other[items]), self.own[items])
        entered = np.where(got.entries == SECOND, self.other[items], items)
        left = np.where(got.entries == SECOND, items, self.other[items])
        return PathState(got.length, np.concatenate([path[:1], entered]),
                         np.concatenate([path[:1], left]))


Fits = Callable[[int, int], bool]  # (route length, node it ends at) -> within energy
Move = tuple[Ints, PathState]


def _accept(graph: Graph, cand: Ints, current: int, fits: Fits | None) -> PathState | None:
    """The state of `cand` if it is really shorter than `current` and fits."""
    st = graph.state(cand)
    if st.length >= current or (fits is not None and not fits(st.length, st.exit_node)):
        return None
    return st


def _pick(graph: Graph, delta: Ints, make: Callable[[int], Ints], current: int,
          fits: Fits | None) -> Move | None:
    """The best-ranked entry of `delta` (most negative first, ties to the lower flat index)
    whose move `make(flat index)`, flown by the rule, is shorter and fits."""
    flat = int(np.argmin(delta))
    if delta.flat[flat] >= 0:
        return None
    cand = make(flat)
    st = _accept(graph, cand, current, fits)
    if st is not None:
        return cand, st
    for other in np.argsort(delta, axis=None, kind="stable")[1:FALLBACKS]:
        if delta.flat[other] >= 0:
            return None
        cand = make(int(other))
        st = _accept(graph, cand, current, fits)
        if st is not None:
            return cand, st
    return None


def _two_opt_step(graph: Graph, path: Ints, st: PathState, fits: Fits | None) -> Move | None:
    """The best improving segment reversal of `path` (first node fixed)."""
    k = len(path) - 1  # nodes after the start
    if k < 2:
        return None
    d, end = graph.d, graph.end
    ins, outs = np.append(st.ins, end), np.append(st.outs, end)
    u, x = outs[0:k], ins[1:k + 1]
    y, z = outs[1:k + 1], ins[2:k + 2]
    delta = (d[u[:, None], y[None, :]] + d[x[:, None], z[None, :]]
             - d[u, x][:, None] - d[y, z][None, :])
    delta[np.tril_indices(k)] = 0

    def make(flat: int) -> Ints:
        i, j = divmod(flat, k)
        return np.concatenate([path[:i + 1], path[i + 1:j + 2][::-1], path[j + 2:]])

    return _pick(graph, delta, make, st.length, fits)


def _or_opt_step(graph: Graph, path: Ints, st: PathState, fits: Fits | None,
                 max_len: int = 3) -> Move | None:
    """The best improving move of a run of 1..max_len items elsewhere, either way round."""
    k = len(path) - 1
    d, end = graph.d, graph.end
    best: Move | None = None
    ins, outs = np.append(st.ins, end), np.append(st.outs, end)
    gaps = np.arange(0, k + 1)
    a, b = outs[gaps], ins[gaps + 1]
    base = d[a, b]
    for length in range(1, min(max_len, k - 1) + 1):
        starts = np.arange(1, k - length + 2)
        first, last = ins[starts], outs[starts + length - 1]
        prev, nxt = outs[starts - 1], ins[starts + length]
        gain = d[prev, first] + d[last, nxt] - d[prev, nxt]
        fwd = d[a[None, :], first[:, None]] + d[last[:, None], b[None, :]] - base[None, :]
        rev = d[a[None, :], last[:, None]] + d[first[:, None], b[None, :]] - base[None, :]
        delta = np.minimum(fwd, rev) - gain[:, None]
        delta[(gaps[None, :] >= starts[:, None] - 1)
              & (gaps[None, :] <= starts[:, None] + length - 1)] = 0

        def make(flat: int, length: int = length, starts: Ints = starts,
                 fwd: Ints = fwd, rev: Ints = rev) -> Ints:
            si, g = divmod(flat, k + 1)
            s = int(starts[si])
            seg = path[s:s + length]
            if rev[si, g] < fwd[si, g]:
                seg = seg[::-1]
            rest = np.concatenate([path[:s], path[s + length:]])
            at = g + 1 if g < s else g + 1 - length
            return np.concatenate([rest[:at], seg, rest[at:]])

        move = _pick(graph, delta, make, st.length, fits)
        if move is not None and (best is None or move[1].length < best[1].length):
            best = move
    return best


def improve_path(graph: Graph, path: Ints, fits: Fits | None = None,
                 max_passes: int = MAX_PASSES) -> Ints:
    """`path` (first node fixed, open end) after best-improvement 2-opt and Or-opt moves until
    neither improves or `max_passes` moves were made. `fits(length, end node)` may veto a move
    (energy)."""
    path = np.asarray(path, dtype=np.int64)
    st = graph.state(path)
    for _ in range(max_passes):
        step = _two_opt_step(graph, path, st, fits) or _or_opt_step(graph, path, st, fits)
        if step is None:
            break
        path, st = step
    return path
