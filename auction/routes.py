"""Bit-exact route geometry for the makespan allocator, and the moves a drone applies to its
own route (2-opt, Or-opt).

Every decision a fleet must agree on is taken in integers: points are whole centimetres in the
auction's ENU frame, a distance is the correctly rounded square root of an exact integer sum
of squares, rounded to the centimetre, and route lengths are integer sums. IEEE 754 makes
those steps identical on x86 and aarch64 (no float reductions, no libm calls), so drones of a
mixed fleet compute the same routes.

Paths here are arrays of local node indices into a small distance matrix built for the job:
index 0 (or the path's first entry) is the drone's start, and the matrix's last index is a
virtual END at zero distance from everything, so an open route is a path from its start to
END and the classic closed-path moves apply unchanged.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

Ints = NDArray[np.int64]

CM_PER_M = 100
MAX_PASSES = 400


def to_cm(points_m: NDArray[np.float64]) -> Ints:
    """ENU metres to whole centimetres."""
    return np.asarray(np.rint(np.asarray(points_m, dtype=np.float64) * CM_PER_M), dtype=np.int64)


def squared(a: Ints, b: Ints) -> Ints:
    """Exact squared distances (cm²) between points `a` and `b` (last axis x, y, z)."""
    dx = a[..., 0] - b[..., 0]
    dy = a[..., 1] - b[..., 1]
    dz = a[..., 2] - b[..., 2]
    return np.asarray(dx * dx + dy * dy + dz * dz, dtype=np.int64)


def rounded_root(sq: Ints) -> Ints:
    """Distances (cm) from exact squared distances."""
    return np.asarray(np.rint(np.sqrt(np.asarray(sq, dtype=np.float64))), dtype=np.int64)


def distances(a: Ints, b: Ints) -> Ints:
    """Distances (cm) between points `a` and `b` (integer cm, broadcastable)."""
    return rounded_root(squared(np.asarray(a), np.asarray(b)))


def matrix_with_end(points: Ints) -> Ints:
    """Pairwise distances between `points` plus a last row/column for the virtual END."""
    k = len(points)
    out = np.zeros((k + 1, k + 1), dtype=np.int64)
    if k:
        out[:k, :k] = distances(points[:, None, :], points[None, :, :])
    return out


def path_length(d: Ints, path: Ints) -> int:
    """Length of the open path `path` (local indices) under matrix `d`."""
    if len(path) < 2:
        return 0
    return int(d[path[:-1], path[1:]].sum())


Feasible = Callable[[Ints], bool]
Move = tuple[int, Ints]


def _pick(delta: Ints, make: Callable[[int], Ints], feasible: Feasible | None) -> Move | None:
    """The most negative entry of `delta` whose move `make(flat index)` is feasible; ties go
    to the lower flat index."""
    flat = int(np.argmin(delta))
    if delta.flat[flat] >= 0:
        return None
    cand = make(flat)
    if feasible is None or feasible(cand):
        return int(delta.flat[flat]), cand
    for other in np.argsort(delta, axis=None, kind="stable")[1:8]:
        if delta.flat[other] >= 0:
            return None
        cand = make(int(other))
        if feasible(cand):
            return int(delta.flat[other]), cand
    return None


def _two_opt_step(d: Ints, path: Ints, end: int, feasible: Feasible | None) -> Move | None:
    """The best improving segment reversal of `path` (first node fixed)."""
    k = len(path) - 1  # nodes after the start
    if k < 2:
        return None
    full = np.append(path, end)
    u, x = full[0:k], full[1:k + 1]
    y, z = full[1:k + 1], full[2:k + 2]
    delta = (d[u[:, None], y[None, :]] + d[x[:, None], z[None, :]]
             - d[u, x][:, None] - d[y, z][None, :])
    delta[np.tril_indices(k)] = 0

    def make(flat: int) -> Ints:
        i, j = divmod(flat, k)
        return np.concatenate([path[:i + 1], path[i + 1:j + 2][::-1], path[j + 2:]])

    return _pick(delta, make, feasible)


def _or_opt_step(d: Ints, path: Ints, end: int, feasible: Feasible | None,
                 max_len: int = 3) -> Move | None:
    """The best improving move of a run of 1..max_len nodes elsewhere, either way round."""
    k = len(path) - 1
    best: Move | None = None
    full = np.append(path, end)
    gaps = np.arange(0, k + 1)
    a, b = full[gaps], full[gaps + 1]
    base = d[a, b]
    for length in range(1, min(max_len, k - 1) + 1):
        starts = np.arange(1, k - length + 2)
        first, last = full[starts], full[starts + length - 1]
        prev, nxt = full[starts - 1], full[starts + length]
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

        move = _pick(delta, make, feasible)
        if move is not None and (best is None or move[0] < best[0]):
            best = move
    return best


def improve_path(d: Ints, path: Ints, feasible: Feasible | None = None,
                 max_passes: int = MAX_PASSES) -> Ints:
    """`path` (first node fixed, open end) after best-improvement 2-opt and Or-opt moves until
    neither improves or `max_passes` moves were made. `feasible(path)` may veto a move (energy);
    `d` must have the virtual END as its last index."""
    end = len(d) - 1
    path = np.asarray(path, dtype=np.int64)
    for _ in range(max_passes):
        step = _two_opt_step(d, path, end, feasible) or _or_opt_step(d, path, end, feasible)
        if step is None:
            break
        path = step[1]
    return path
