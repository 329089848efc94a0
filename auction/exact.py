"""Bit-exact geometry: every decision a fleet must agree on is taken in integers.

Points are whole centimetres in the auction's ENU frame, a distance is the correctly rounded
square root of an exact integer sum of squares, rounded to the centimetre, and route lengths
are integer sums. IEEE 754 makes those steps identical on x86 and aarch64 (no float
reductions, no libm calls), so drones of a mixed fleet compute the same routes.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

Ints = NDArray[np.int64]

CM_PER_M = 100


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
    """Pairwise distances between `points` plus a last row/column for a virtual END at zero
    distance from everything (so an open route is a path to END)."""
    k = len(points)
    out = np.zeros((k + 1, k + 1), dtype=np.int64)
    if k:
        out[:k, :k] = distances(points[:, None, :], points[None, :, :])
    return out


def path_length(d: Ints, path: Ints) -> int:
    """Length of the open path `path` (node indices) under matrix `d`."""
    if len(path) < 2:
        return 0
    return int(d[path[:-1], path[1:]].sum())
