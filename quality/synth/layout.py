"""Plant geometry: where module tables, frames, cell gaps and ground fall on the pixel grid.

A plant is separable in its own frame (tables are axis-aligned rectangles repeating along
rows), so each structure's anti-aliased coverage is the outer product of two 1-D coverage
profiles. That keeps rendering a few array products per frame instead of per-pixel logic.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float32]
IntArray = NDArray[np.int64]

_SUBSAMPLES = 4


@dataclass(frozen=True)
class AxisLayout:
    """Module tables along one axis of the plant frame, in pixels."""

    cells: int            # cells per module along this axis
    cell_px: float
    modules: int          # modules per table along this axis
    frame_px: float       # aluminium module frame width
    module_gap_px: float  # gap between neighbouring modules of a table
    cell_gap_px: float    # backsheet visible between cells
    table_gap_px: float   # ground between neighbouring tables
    offset_px: float

    @property
    def module_px(self) -> float:
        return self.cells * self.cell_px + 2.0 * self.frame_px

    @property
    def table_px(self) -> float:
        return self.modules * self.module_px + (self.modules - 1) * self.module_gap_px

    @property
    def period_px(self) -> float:
        return self.table_px + self.table_gap_px


@dataclass(frozen=True)
class AxisProfile:
    """Anti-aliased coverage of each structure per pixel along one axis, and indices."""

    table: FloatArray   # inside a table's footprint (modules and the gaps between them)
    module: FloatArray  # inside a module (frame included)
    inner: FloatArray   # inside a module's frame
    cell: FloatArray    # inside a cell (not on a gap line)
    module_index: IntArray  # global module number at the pixel centre
    cell_index: IntArray    # global cell number at the pixel centre (clamped into its module)


def _structure(pos: NDArray[np.float64], axis: AxisLayout) -> tuple[NDArray[np.bool_], ...]:
    rel = pos - axis.offset_px
    table_no = np.floor(rel / axis.period_px)
    u = rel - table_no * axis.period_px
    in_table = u < axis.table_px
    pitch = axis.module_px + axis.module_gap_px
    module_no = np.minimum(np.floor(u / pitch), axis.modules - 1)
    w = u - module_no * pitch
    in_module = in_table & (w < axis.module_px)
    in_inner = in_module & (w >= axis.frame_px) & (w < axis.module_px - axis.frame_px)
    c = (w - axis.frame_px) / axis.cell_px
    within = (c - np.floor(c)) * axis.cell_px
    half_gap = axis.cell_gap_px / 2.0
    in_cell = in_inner & (within >= half_gap) & (within < axis.cell_px - half_gap)
    return in_table, in_module, in_inner, in_cell


def axis_profile(n_px: int, axis: AxisLayout) -> AxisProfile:
    """Coverage profiles for `n_px` pixels, supersampled for anti-aliasing."""
    fine = (np.arange(n_px)[:, None] + (np.arange(_SUBSAMPLES) + 0.5) / _SUBSAMPLES).ravel()
    coverage = [
        s.reshape(n_px, _SUBSAMPLES).mean(axis=1).astype(np.float32)
        for s in _structure(fine, axis)
    ]
    centre = np.arange(n_px) + 0.5
    rel = centre - axis.offset_px
    table_no = np.floor(rel / axis.period_px)
    u = rel - table_no * axis.period_px
    pitch = axis.module_px + axis.module_gap_px
    module_no = np.clip(np.floor(u / pitch), 0, axis.modules - 1)
    w = u - module_no * pitch
    cell_no = np.clip(np.floor((w - axis.frame_px) / axis.cell_px), 0, axis.cells - 1)
    module_index = (table_no * axis.modules + module_no).astype(np.int64)
    return AxisProfile(
        table=coverage[0], module=coverage[1], inner=coverage[2], cell=coverage[3],
        module_index=module_index,
        cell_index=module_index * axis.cells + cell_no.astype(np.int64),
    )


def soft_band(n_px: int, start: float, width: float, softness: float) -> FloatArray:
    """A 1-D band [start, start+width) with linear ramps `softness` pixels wide."""
    pos = np.arange(n_px, dtype=np.float32) + 0.5
    ramp = max(softness, 1e-3)
    rise = np.clip((pos - start) / ramp + 0.5, 0.0, 1.0)
    fall = np.clip((start + width - pos) / ramp + 0.5, 0.0, 1.0)
    return np.asarray(rise * fall, np.float32)


def shifted(profile: FloatArray, shift_px: float) -> FloatArray:
    """`profile` moved by `shift_px` pixels (linear interpolation, edge values held)."""
    pos = np.arange(profile.size, dtype=np.float32) - np.float32(shift_px)
    return np.asarray(np.interp(pos, np.arange(profile.size), profile), np.float32)


def outer(row: FloatArray, col: FloatArray) -> FloatArray:
    """2-D coverage from a y profile (`row` per image row) and an x profile."""
    return np.asarray(np.multiply.outer(row, col), np.float32)


def index_grid(y_index: IntArray, x_index: IntArray, table: FloatArray) -> FloatArray:
    """Look up a per-cell (or per-module) value table by global y/x indices per pixel."""
    ny, nx = table.shape
    iy = np.mod(y_index, ny)
    ix = np.mod(x_index, nx)
    flat = (iy[:, None] * nx + ix[None, :]).ravel()
    return np.asarray(table.ravel()[flat].reshape(y_index.size, x_index.size), np.float32)
