"""Coverage accounting: how much of the targets the frames' footprints cover, the worst
ground resolution over them, and what is left as re-fly work.

Coverage is the part of the targets' area inside at least one footprint. The uncovered
ground becomes **gaps**: for each pass, the runs of its captures whose cells (see
`survey.passes`) still hold uncovered area of the pass's tables. Each run is a new pass
(`<pass>~<k>`, k its first capture) flying only that stretch, with the same captures at the
same places. Because the cells of a plan cover every table and lie inside their capture's
footprint, re-flying the gaps closes them; because each bit of ground lies in one cell of
one pass, accepted frames of neighbouring passes are never flown again.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray

from survey.passes import Pass, refly_id
from survey.plant import Target

GRID_M = 1e-6
"""Overlay precision: coordinates are snapped to a micrometre grid, which keeps GEOS's
overlays robust where floating-point edges nearly coincide (abutting cells, footprints
sharing an edge); without it a union of abutting cells can lose some of them."""
MIN_GAP_AREA_M2 = 0.01
"""Uncovered ground smaller than this in a capture's cell (a tenth of a module cell's area)
is floating-point dust, not a gap."""

GEOMETRY_COLLECTION = 7
"""shapely's type id of a GeometryCollection."""


@dataclass(frozen=True)
class Coverage:
    """What a set of footprints covers of the targets (areas in m², GSD in metres)."""

    target_area_m2: float
    uncovered_m2: float
    gsd_m_max: float | None
    frames_over_targets: int
    frames_too_coarse: int
    uncovered: dict[str, Any] = field(repr=False)
    """Target id → its uncovered part (ENU), for targets with any."""

    @property
    def fraction(self) -> float:
        if self.target_area_m2 <= 0.0:
            return 1.0
        return max(0.0, 1.0 - self.uncovered_m2 / self.target_area_m2)


def measure(targets: Sequence[Target], footprints: Sequence[Any] | NDArray[Any],
            gsd_m: Sequence[float] | None = None, max_gsd_m: float | None = None) -> Coverage:
    """Coverage of `targets` by ENU `footprints`; `gsd_m[i]` is frame i's ground resolution.
    Frames coarser than `max_gsd_m` do not count (they do not meet the asked resolution)."""
    prints = np.asarray(footprints, dtype=object).reshape(-1)
    coarse = 0
    gsd: NDArray[np.float64] | None = None
    if gsd_m is not None and max_gsd_m is not None:
        fine = np.asarray(gsd_m, dtype=np.float64) <= max_gsd_m
        coarse = int((~fine).sum())
        prints = prints[fine]
        gsd = np.asarray(gsd_m, dtype=np.float64)[fine]
    else:
        gsd = np.asarray(gsd_m, dtype=np.float64) if gsd_m is not None else None
    shapes = np.array([t.enu for t in targets], dtype=object)
    total = float(shapely.area(shapes).sum()) if len(shapes) else 0.0
    if len(prints) == 0 or len(shapes) == 0:
        return Coverage(total, total, None, 0, coarse,
                        {t.id: t.enu for t in targets if t.enu.area > 0})
    target_index, frame_index = shapely.STRtree(prints).query(shapes, predicate="intersects")
    shapely.prepare(shapes)
    inside = ~shapely.touches(shapes[target_index], prints[frame_index])
    target_index, frame_index = target_index[inside], frame_index[inside]
    rest = _subtract(shapes, prints, target_index, frame_index)
    areas = shapely.area(rest)
    uncovered = {t.id: rest[i] for i, t in enumerate(targets) if areas[i] > 0.0}
    used = np.unique(frame_index)
    worst = float(gsd[used].max()) if gsd is not None and len(used) else None
    return Coverage(total, float(areas.sum()), worst, len(used), coarse, uncovered)


def _subtract(shapes: Any, prints: Any, target_index: Any, frame_index: Any) -> Any:
    """Each target less every footprint paired with it: one vectorised difference per
    round, the footprints whose centres lie nearest the target first, so that most targets
    are used up in a few rounds."""
    distance = shapely.distance(shapely.centroid(prints[frame_index]), shapes[target_index])
    order = np.lexsort((frame_index, distance, target_index))
    target_index, frame_index = target_index[order], frame_index[order]
    numbers = np.arange(len(shapes))
    starts = np.searchsorted(target_index, numbers)
    ends = np.searchsorted(target_index, numbers, side="right")
    rest = shapes.copy()
    active = np.flatnonzero(ends > starts)
    k = 0
    while len(active):
        pick = starts[active] + k
        left = pick < ends[active]
        active, pick = active[left], pick[left]
        if len(active) == 0:
            break
        rest[active] = _areas_only(shapely.difference(rest[active], prints[frame_index[pick]],
                                                      grid_size=GRID_M))
        active = active[~shapely.is_empty(rest[active])]
        k += 1
    return rest


def _areas_only(geoms: Any) -> Any:
    """`geoms` with any slivers snapping to the grid left as lines or points dropped: a
    difference may return a collection of mixed dimensions, which the next difference
    refuses."""
    mixed = np.flatnonzero(shapely.get_type_id(geoms) == GEOMETRY_COLLECTION)
    for i in mixed:
        parts = shapely.get_parts(geoms[i])
        polygons = parts[shapely.get_dimensions(parts) == 2]
        geoms[i] = shapely.union_all(polygons) if len(polygons) else shapely.Polygon()
    return geoms


@dataclass(frozen=True)
class Gaps:
    """Re-fly work: sub-passes of the given passes; `unattributed_m2` is uncovered ground
    that lies in no pass's cells (a plan that does not cover its targets)."""

    passes: tuple[Pass, ...]
    unattributed_m2: float


def _runs(flags: Sequence[bool]) -> list[tuple[int, int]]:
    runs: list[tuple[int, int]] = []
    start = None
    for i, flag in enumerate(flags):
        if flag and start is None:
            start = i
        elif not flag and start is not None:
            runs.append((start, i - 1))
            start = None
    if start is not None:
        runs.append((start, len(flags) - 1))
    return runs


def gaps(passes: Sequence[Pass], coverage: Coverage,
         min_area_m2: float = MIN_GAP_AREA_M2) -> Gaps:
    """The stretches of `passes` to fly again so that the uncovered ground gets imaged.
    Give the plan's own passes: each piece of ground is then answered for by one pass."""
    if not coverage.uncovered:
        return Gaps((), 0.0)
    refly: list[Pass] = []
    cells_of: dict[str, list[Any]] = {}
    for p in passes:
        holes = [coverage.uncovered[t] for t in p.targets if t in coverage.uncovered]
        cells = p.cells()
        for t in p.targets:
            cells_of.setdefault(t, []).append(cells)
        if not holes:
            continue
        hole = shapely.union_all(holes, grid_size=GRID_M)
        needed = shapely.area(shapely.intersection(cells, hole, grid_size=GRID_M)) > min_area_m2
        for first, last in _runs(needed.tolist()):
            refly.append(p.stretch(first, last, refly_id(p.id, first)))
    stray = 0.0
    for target_id, hole in coverage.uncovered.items():
        cells = cells_of.get(target_id)
        rest = hole if not cells else shapely.difference(
            hole, shapely.union_all(np.concatenate(cells), grid_size=GRID_M), grid_size=GRID_M)
        if rest.area > min_area_m2:
            stray += float(rest.area)
    return Gaps(tuple(refly), stray)
