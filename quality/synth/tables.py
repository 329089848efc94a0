"""PV tables from their ground polygons: the module grid each one holds and its texture.

A table polygon (ENU metres) is fitted with its minimum-area rectangle: the long side is
the row's axis ("along"), the short side its depth ("across"). The modules fill the
rectangle exactly: portrait (long side across the row) when the depth holds at least
three quarters of a module's long side, so a ~4 m fixed-tilt table is 2-in-portrait and a
~2.4 m tracker 1-in-portrait; their count along the row is the nearest whole number, and
a module is stretched or squeezed by a few percent to fit. A module whose corners are not
all inside a non-rectangular polygon is left out. Each table's random properties (cell
tint, module temperatures, hot cells, active bypass diodes) come from its own generator,
seeded by the world seed and the polygon's coordinates: the same in every frame.

Textures are drawn in the table's own axis-aligned frame with the separable coverage
profiles of `quality.synth.layout` (anti-aliased, a few array products) at about the
frame's ground sampling, and warped into the image in one resampling.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from quality.synth.layout import AxisLayout, AxisProfile, axis_profile, index_grid

FloatArray = NDArray[np.float32]
Matrix = NDArray[np.float64]

PORTRAIT_DEPTH_RATIO = 0.75
NO_NEIGHBOUR_PX = 1e9        # one table per texture: the next "table" is out of reach
MARGIN_M = 0.05              # texture border around a table, for the anti-aliased edge
MAX_TEXTURE_PX = 40_000_000  # a single table's texture; coarser sampling beyond it
_NO_ADDEND = np.empty((0, 0), np.float32)  # cv2.gemm's third matrix, unused (beta 0)


@dataclass(frozen=True)
class ModuleSpec:
    """A PV module: nominal size, cell grid, frame, and the gaps in a table."""

    long_m: float = 2.0
    short_m: float = 1.0
    cells_long: int = 10
    cells_short: int = 6
    frame_m: float = 0.035
    gap_m: float = 0.02       # between neighbouring modules of a table
    cell_gap_m: float = 0.003  # backsheet visible between cells


@dataclass(frozen=True)
class Table:
    """A table's own frame and module grid.

    Table coordinates (u, v) in metres: u from 0 to `length_m` along the row, v from 0 to
    `depth_m` across it; `world_from_table` maps (u, v, 1) to ENU (east, north, 1).
    """

    world_from_table: Matrix
    length_m: float
    depth_m: float
    modules_along: int
    modules_across: int
    cells_along: int          # per module
    cells_across: int
    ident: int                # from the polygon: seeds this table's random properties
    present: NDArray[np.bool_]  # modules_across × modules_along: inside the polygon
    bounds: tuple[float, float, float, float]  # ENU east/north min, max of the polygon


def _canonical_axes(corners: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
    """Origin corner and unit axes (along, across) of a rectangle's four corners, chosen
    the same way whatever the corner order: along points east (or north if exactly N-S),
    across 90° counter-clockwise from it, origin where both coordinates are smallest."""
    edges = [corners[(i + 1) % 4] - corners[i] for i in range(2)]
    lengths = [float(np.hypot(*e)) for e in edges]
    long_i = 0 if lengths[0] >= lengths[1] else 1
    along = edges[long_i] / max(lengths[long_i], 1e-12)
    if along[0] < -1e-12 or (abs(along[0]) <= 1e-12 and along[1] < 0):
        along = -along
    across = np.array([-along[1], along[0]])
    u = corners @ along
    v = corners @ across
    origin = along * u.min() + across * v.min()
    return origin, along, across, np.array([u.max() - u.min(), v.max() - v.min()])


def table_from_polygon(ring: NDArray[np.float64], spec: ModuleSpec) -> Table:
    """The table a polygon (N×2 ENU metres, N ≥ 3, closed or not) stands for.

    ValueError for a ring that is not N×2 finite numbers or encloses no area.
    """
    points = np.asarray(ring, np.float64)
    if points.ndim != 2 or points.shape[1] != 2 or points.shape[0] < 3:
        raise ValueError(f"a table polygon must be N×2 ENU metres with N >= 3, "
                         f"got shape {points.shape}")
    if not np.all(np.isfinite(points)):
        raise ValueError("a table polygon has a coordinate that is not a finite number")
    centre = points.mean(axis=0)
    local = (points - centre).astype(np.float32)
    if abs(cv2.contourArea(local)) < 1e-4:
        raise ValueError("a table polygon encloses no area")
    corners = cv2.boxPoints(cv2.minAreaRect(local)).astype(np.float64)
    origin, along, across, (length, depth) = _canonical_axes(corners)
    portrait = depth >= PORTRAIT_DEPTH_RATIO * spec.long_m
    module_depth = spec.long_m if portrait else spec.short_m
    module_length = spec.short_m if portrait else spec.long_m
    n_across = max(1, round((depth + spec.gap_m) / (module_depth + spec.gap_m)))
    n_along = max(1, round((length + spec.gap_m) / (module_length + spec.gap_m)))
    world_from_table = np.array([[along[0], across[0], origin[0] + centre[0]],
                                 [along[1], across[1], origin[1] + centre[1]],
                                 [0.0, 0.0, 1.0]])
    table = Table(
        world_from_table=world_from_table, length_m=float(length), depth_m=float(depth),
        modules_along=n_along, modules_across=n_across,
        cells_along=spec.cells_short if portrait else spec.cells_long,
        cells_across=spec.cells_long if portrait else spec.cells_short,
        ident=zlib.crc32(np.round(points * 1000.0).astype(np.int64).tobytes()),
        present=np.ones((n_across, n_along), bool),
        bounds=(float(points[:, 0].min()), float(points[:, 1].min()),
                float(points[:, 0].max()), float(points[:, 1].max())),
    )
    table_from_world = np.linalg.inv(world_from_table)
    polygon_uv = (np.column_stack([points, np.ones(len(points))]) @ table_from_world.T)[:, :2]
    return _with_present_modules(table, polygon_uv, spec)


def _with_present_modules(table: Table, polygon_uv: NDArray[np.float64],
                          spec: ModuleSpec) -> Table:
    """Mark the modules whose corners are not all inside the polygon (given in table
    coordinates) as absent."""
    area = abs(cv2.contourArea(polygon_uv.astype(np.float32)))
    if area >= table.length_m * table.depth_m * (1.0 - 1e-6):
        return table  # the polygon is its rectangle
    pitch_u = (table.length_m + spec.gap_m) / table.modules_along
    pitch_v = (table.depth_m + spec.gap_m) / table.modules_across
    inset = 0.01
    contour = polygon_uv.astype(np.float32).reshape(-1, 1, 2)
    present = np.zeros_like(table.present)
    for j in range(table.modules_across):
        for i in range(table.modules_along):
            u0, v0 = i * pitch_u + inset, j * pitch_v + inset
            u1 = (i + 1) * pitch_u - spec.gap_m - inset
            v1 = (j + 1) * pitch_v - spec.gap_m - inset
            present[j, i] = all(cv2.pointPolygonTest(contour, (u, v), False) >= 0
                                for u, v in ((u0, v0), (u1, v0), (u1, v1), (u0, v1)))
    return Table(**{**table.__dict__, "present": present})


def _axis(modules: int, cells: int, length_m: float, spec: ModuleSpec, *, texel_m: float,
          start_m: float) -> AxisLayout:
    module_m = (length_m - (modules - 1) * spec.gap_m) / modules
    cell_m = max(module_m - 2.0 * spec.frame_m, 1e-3) / cells
    return AxisLayout(cells=cells, cell_px=cell_m / texel_m, modules=modules,
                      frame_px=spec.frame_m / texel_m, module_gap_px=spec.gap_m / texel_m,
                      cell_gap_px=spec.cell_gap_m / texel_m, table_gap_px=NO_NEIGHBOUR_PX,
                      offset_px=-start_m / texel_m)


@dataclass(frozen=True)
class TableTexels:
    """The texels of a table window: the anti-aliased coverage profiles along and across
    (each material's 2-D coverage is the outer product of its two profiles), which cell
    each texel row and column falls in, and `keep`, the texels of modules that are
    present (None when all are)."""

    along: AxisProfile
    across: AxisProfile
    rows: NDArray[np.intp]
    cols: NDArray[np.intp]
    keep: FloatArray | None
    u: FloatArray  # table metres at the centre of each texel column
    v: FloatArray  # and row
    texel_m: float

    @property
    def origin(self) -> tuple[float, float]:
        """Table coordinates of the first texel's corner."""
        half = 0.5 * self.texel_m
        return float(self.u[0]) - half, float(self.v[0]) - half

    def separable(self, *, whole: float = 0.0, module: float = 0.0, inner: float = 0.0,
                  cell: float = 0.0) -> FloatArray:
        """A weighted sum of material coverages, as one small matrix product: `whole` is
        the table's footprint, `module` a module with its frame, `inner` inside the frame,
        `cell` a cell (so frame = module − inner, backsheet = inner − cell, gap = whole −
        module)."""
        weights = np.array([whole, module, inner, cell], np.float32)
        y, x = self.across, self.along
        left = np.stack([y.table, y.module, y.inner, y.cell], axis=1) * weights
        right = np.stack([x.table, x.module, x.inner, x.cell])
        out = np.asarray(cv2.gemm(np.asarray(left, np.float32), right, 1.0, _NO_ADDEND, 0.0),
                         np.float32)
        if self.keep is not None:
            out *= self.keep
        return out

    def per_cell(self, values: FloatArray, row_weight: FloatArray,
                 col_weight: FloatArray) -> FloatArray:
        """`values` (one per cell, rows across × columns along) at every texel, times the
        outer product of `row_weight` and `col_weight` (a coverage profile, say)."""
        out = np.asarray((values[self.rows] * row_weight[:, None])[:, self.cols], np.float32)
        out *= col_weight[None, :]
        if self.keep is not None:
            out *= self.keep
        return out


def texels(table: Table, spec: ModuleSpec, window: tuple[float, float, float, float],
           texel_m: float) -> TableTexels:
    """The texels of `window` (u0, v0, u1, v1 in table metres) at `texel_m` metres each.
    Texels sit on a grid anchored at the table's origin, so two frames that see the same
    part of a table sample its texture at the same places."""
    u0, v0 = (math.floor(w / texel_m) * texel_m for w in window[:2])
    u1, v1 = window[2:]
    nu, nv = max(1, math.ceil((u1 - u0) / texel_m)), max(1, math.ceil((v1 - v0) / texel_m))
    px = axis_profile(nu, _axis(table.modules_along, table.cells_along, table.length_m,
                                spec, texel_m=texel_m, start_m=u0))
    py = axis_profile(nv, _axis(table.modules_across, table.cells_across, table.depth_m,
                                spec, texel_m=texel_m, start_m=v0))
    keep = None
    if not table.present.all():
        keep = index_grid(py.module_index, px.module_index, table.present.astype(np.float32))
    # texels off the table have out-of-range cell numbers; their coverage is zero
    rows = np.clip(py.cell_index, 0, table.modules_across * table.cells_across - 1)
    cols = np.clip(px.cell_index, 0, table.modules_along * table.cells_along - 1)
    return TableTexels(along=px, across=py, rows=rows.astype(np.intp),
                       cols=cols.astype(np.intp), keep=keep,
                       u=np.asarray(u0 + (np.arange(nu) + 0.5) * texel_m, np.float32),
                       v=np.asarray(v0 + (np.arange(nv) + 0.5) * texel_m, np.float32),
                       texel_m=texel_m)


def window_in_table(table: Table, footprint: NDArray[np.float64],
                    ) -> tuple[float, float, float, float] | None:
    """The part of the table (plus a margin) inside a frame's convex ground footprint
    (4×2 ENU), as (u0, v0, u1, v1) table metres; None when the frame misses it."""
    table_from_world = np.linalg.inv(table.world_from_table)
    quad = np.column_stack([footprint, np.ones(len(footprint))]) @ table_from_world.T
    rect = np.array([[-MARGIN_M, -MARGIN_M], [table.length_m + MARGIN_M, -MARGIN_M],
                     [table.length_m + MARGIN_M, table.depth_m + MARGIN_M],
                     [-MARGIN_M, table.depth_m + MARGIN_M]], np.float32)
    area, inside = cv2.intersectConvexConvex(rect, quad[:, :2].astype(np.float32))
    if area <= 0.0 or inside is None:
        return None
    lo, hi = inside.reshape(-1, 2).min(axis=0), inside.reshape(-1, 2).max(axis=0)
    return (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))


def cell_values(table: Table, world_seed: int, purpose: int, mean: float, sigma: float,
                ) -> FloatArray:
    """A normal draw per cell of `table` (rows across, columns along), the same in every
    frame for the same world seed and purpose."""
    rng = np.random.default_rng([world_seed, table.ident, purpose])
    shape = (table.modules_across * table.cells_across, table.modules_along * table.cells_along)
    return rng.normal(mean, sigma, shape).astype(np.float32)


def per_module(values: FloatArray, table: Table) -> FloatArray:
    """A per-module array (modules_across × modules_along) expanded to one value per cell."""
    ones = np.ones((table.cells_across, table.cells_along), np.float32)
    return np.asarray(np.kron(values, ones), np.float32)


def paste(planes: list[FloatArray], layers: list[FloatArray], colours: list[list[float]],
          alpha: FloatArray, image_from_texel: Matrix) -> None:
    """Composite a table texture into the image `planes` in place, through the homography
    from texel centres to OpenCV pixel centres: plane k becomes plane·(1 − alpha) +
    Σ_j colours[k][j]·layer_j, the layers being premultiplied by `alpha`. Each layer is
    warped on its own (single planes warp faster than interleaved ones) and only over the
    table's bounding box."""
    height, width = planes[0].shape
    th, tw = alpha.shape
    corners = np.array([[-1.0, -1.0, 1.0], [tw, -1.0, 1.0], [tw, th, 1.0], [-1.0, th, 1.0]])
    mapped = corners @ image_from_texel.T
    if np.any(mapped[:, 2] <= 0.0):
        return  # cannot happen for a window cut to the footprint; never draw behind
    xy = mapped[:, :2] / mapped[:, 2:3]
    x0, y0 = (max(0, math.floor(v) - 1) for v in xy.min(axis=0))
    x1 = min(width, math.ceil(xy[:, 0].max()) + 2)
    y1 = min(height, math.ceil(xy[:, 1].max()) + 2)
    if x1 <= x0 or y1 <= y0:
        return
    roi = np.array([[1.0, 0.0, -x0], [0.0, 1.0, -y0], [0.0, 0.0, 1.0]]) @ image_from_texel

    def warp(layer: FloatArray) -> FloatArray:
        return np.asarray(cv2.warpPerspective(layer, roi, (x1 - x0, y1 - y0),
                                              flags=cv2.INTER_LINEAR,
                                              borderMode=cv2.BORDER_CONSTANT, borderValue=0),
                          np.float32)

    keep = warp(alpha)
    np.subtract(np.float32(1.0), keep, out=keep)
    warped = [warp(layer) for layer in layers]
    for plane, weights in zip(planes, colours, strict=True):
        target = plane[y0:y1, x0:x1]  # a view: OpenCV writes through it
        cv2.multiply(target, keep, dst=target)
        for weight, layer in zip(weights, warped, strict=True):
            if weight != 0.0:
                cv2.scaleAdd(layer, weight, target, dst=target)
