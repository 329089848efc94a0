"""Flight lines across a block: parallel to its rows, `spacing` apart (the footprint's width
less the side overlap), centred on the block so that every table lies within the usable
half-width of a line's footprint. Each line is responsible for a band of ground: half-way to
its neighbours, or the usable half-width at the block's edges."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray

from survey.captures import even_cover
from survey.rows import Block


@dataclass(frozen=True)
class Line:
    """A flight line at across-track offset `v` of its block's frame, and its band
    `(lo, hi)` of ground relative to `v` (lo < 0 < hi), positive to the left of the rows'
    direction."""

    index: int
    v: float
    band: tuple[float, float]


class BlockFrame:
    """A block's own axes: u along its rows, v across them (left of u), metres."""

    def __init__(self, axis_deg: float) -> None:
        a = math.radians(axis_deg)
        self.cos, self.sin = math.cos(a), math.sin(a)

    def to_block(self, geometry: Any) -> Any:
        c, s = self.cos, self.sin
        return shapely.transform(geometry, lambda p: p @ np.array([[c, -s], [s, c]]))

    def to_enu(self, uv: NDArray[np.float64]) -> NDArray[np.float64]:
        c, s = self.cos, self.sin
        enu: NDArray[np.float64] = np.asarray(uv, dtype=np.float64) @ np.array([[c, s], [-s, c]])
        return enu

    @property
    def along(self) -> NDArray[np.float64]:
        """The rows' direction as an (east, north) unit vector."""
        return np.array([self.cos, self.sin])


def lay_lines(v_min: float, v_max: float, spacing: float, reach: float) -> list[Line]:
    """Lines covering [v_min, v_max] across, each point within `reach` of a line."""
    first, count = even_cover(v_min, v_max, spacing, reach)
    offsets = [first + k * spacing for k in range(count)]
    lines = []
    for k, v in enumerate(offsets):
        lo = -reach if k == 0 else -spacing / 2
        hi = reach if k == count - 1 else spacing / 2
        lines.append(Line(k + 1, v, (lo, hi)))
    return lines


def block_lines(block: Block, frame: BlockFrame, spacing: float,
                reach: float) -> tuple[list[Line], Sequence[Any]]:
    """The block's lines and its tables in the block frame."""
    local = [frame.to_block(t.polygon) for t in block.tables]
    _, v_min, _, v_max = shapely.total_bounds(local)
    return lay_lines(float(v_min), float(v_max), spacing, reach), local
