"""Grouping tables into blocks: neighbouring tables with the same orientation form one block,
whose flight lines run parallel to its rows.

A table's orientation is the long axis of its minimum rotated rectangle. Tables that are
nearly square (arrays drawn as one polygon, short stubs) have no orientation of their own:
they join the block of a neighbour, or, with no oriented neighbour, form blocks oriented
along the long axis of their union. Two tables are neighbours when the gap between them is
at most the join distance (the planner uses the flight-line spacing: a gap narrower than
one line spacing cannot hold a line of its own).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely

ORIENTATION_TOLERANCE_DEG = 5.0
"""Tables whose long axes differ by more than this belong to different blocks."""

ORIENTED_ASPECT = 1.5
"""A table at least this much longer than wide has an orientation of its own."""


@dataclass(frozen=True)
class Table:
    """One polygon to image (a target, or one part of a multi-part target), in ENU metres."""

    target_id: str
    polygon: Any


@dataclass(frozen=True)
class Block:
    """Tables flown with one set of parallel lines; `axis_deg` is the rows' direction,
    degrees counter-clockwise from east, in (-90, 90]."""

    id: str
    axis_deg: float
    tables: tuple[Table, ...]


def axis_of(polygon: Any) -> tuple[float, float]:
    """(long-axis angle in (-90, 90], long/short aspect) of a polygon's minimum rectangle."""
    rectangle = shapely.minimum_rotated_rectangle(polygon)
    coords = np.asarray(rectangle.exterior.coords)[:3] if rectangle.geom_type == "Polygon" \
        else np.asarray(polygon.exterior.coords)[:3]
    edges = np.diff(coords, axis=0)
    lengths = np.hypot(edges[:, 0], edges[:, 1])
    long_edge = edges[int(np.argmax(lengths))]
    short = float(lengths.min())
    aspect = float(lengths.max() / short) if short > 0 else math.inf
    return normalise_axis(math.degrees(math.atan2(long_edge[1], long_edge[0]))), aspect


def normalise_axis(deg: float) -> float:
    """An undirected axis angle folded into (-90, 90]."""
    folded = math.fmod(deg, 180.0)
    if folded <= -90.0:
        folded += 180.0
    elif folded > 90.0:
        folded -= 180.0
    return folded


def axis_difference(a: float, b: float) -> float:
    """Angle between two undirected axes, degrees in [0, 90]."""
    d = abs(normalise_axis(a - b))
    return min(d, 180.0 - d)


def mean_axis(angles: Sequence[float], weights: Sequence[float]) -> float:
    """Weighted mean of undirected axes (by doubling the angles)."""
    doubled = np.radians(np.asarray(angles) * 2.0)
    w = np.asarray(weights)
    return normalise_axis(math.degrees(math.atan2(float((w * np.sin(doubled)).sum()),
                                                  float((w * np.cos(doubled)).sum()))) / 2.0)


class _Components:
    def __init__(self, n: int) -> None:
        self.parent = list(range(n))

    def find(self, i: int) -> int:
        while self.parent[i] != i:
            self.parent[i] = self.parent[self.parent[i]]
            i = self.parent[i]
        return i

    def join(self, i: int, j: int) -> None:
        a, b = self.find(i), self.find(j)
        if a != b:
            self.parent[max(a, b)] = min(a, b)


def group_blocks(tables: Sequence[Table], join_m: float) -> list[Block]:
    """Blocks of `tables`, ordered south to north then west to east, ids B1, B2, ..."""
    if not tables:
        return []
    polygons = [t.polygon for t in tables]
    axes = [axis_of(p) for p in polygons]
    oriented = [aspect >= ORIENTED_ASPECT for _, aspect in axes]
    tree = shapely.STRtree(polygons)
    left, right = tree.query(polygons, predicate="dwithin", distance=join_m)
    pairs = [(int(i), int(j)) for i, j in zip(left, right, strict=True) if i < j]
    parts = _Components(len(tables))
    for i, j in pairs:
        if oriented[i] and oriented[j] and axis_difference(axes[i][0], axes[j][0]) <= \
                ORIENTATION_TOLERANCE_DEG:
            parts.join(i, j)
    nearest: dict[int, tuple[float, int]] = {}
    for i, j in pairs:
        if oriented[i] != oriented[j]:
            loose, anchor = (j, i) if oriented[i] else (i, j)
            gap = float(polygons[loose].distance(polygons[anchor]))
            if loose not in nearest or gap < nearest[loose][0]:
                nearest[loose] = (gap, anchor)
    for loose, (_, anchor) in nearest.items():
        parts.join(loose, anchor)
    for i, j in pairs:
        if not oriented[i] and not oriented[j] and i not in nearest and j not in nearest:
            parts.join(i, j)
    members: dict[int, list[int]] = {}
    for i in range(len(tables)):
        members.setdefault(parts.find(i), []).append(i)
    blocks = []
    for indices in members.values():
        with_axis = [i for i in indices if oriented[i]]
        if with_axis:
            axis = mean_axis([axes[i][0] for i in with_axis],
                             [polygons[i].area for i in with_axis])
        else:
            axis = axis_of(shapely.convex_hull(shapely.multipolygons(
                [polygons[i] for i in indices])))[0]
        blocks.append((axis, indices))
    centres = []
    for _, indices in blocks:
        x0, y0, x1, y1 = shapely.total_bounds([polygons[i] for i in indices])
        centres.append((round(float(y0 + y1) / 2, 3), round(float(x0 + x1) / 2, 3)))
    order = sorted(range(len(blocks)), key=lambda b: centres[b])
    return [Block(f"B{k + 1}", blocks[b][0], tuple(tables[i] for i in sorted(blocks[b][1])))
            for k, b in enumerate(order)]
