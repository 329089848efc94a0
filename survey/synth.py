"""Synthetic plants for tests, the demo and the benchmarks, as GeoJSON documents: blocks of
parallel rows of rectangular tables, laid out in metres and placed at a (lon, lat) origin
(the south-west corner of the layout before rotation). Deterministic: the same arguments
give the same file.

Presets follow published plant geometry: fixed-tilt tables of 2 modules in portrait are
about 4 m deep and 20-35 m long, rows 8-11 m apart; single-axis trackers are about 2.4 m
wide, 60-100 m long, 5.5-7 m apart, north-south.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from survey.defaults import EXAMPLE_PLANTS
from survey.footprints import LONLAT_DECIMALS
from survey.geo import EnuFrame

DEFAULT_ORIGIN = (-5.9876, 37.4419)
"""(lon, lat) of the demo plant: near Seville, a region of large PV plants."""


@dataclass(frozen=True)
class BlockLayout:
    """A block of `rows` rows, each of `tables` tables `length_m` x `depth_m` with
    `gap_m` between tables; rows `pitch_m` apart. `split_after` tables a `road_m` road
    crosses every row (0: no road)."""

    rows: int
    tables: int
    length_m: float
    depth_m: float
    pitch_m: float
    gap_m: float = 1.0
    split_after: int = 0
    road_m: float = 0.0

    @property
    def row_length_m(self) -> float:
        road = self.road_m - self.gap_m if 0 < self.split_after < self.tables else 0.0
        return self.tables * self.length_m + (self.tables - 1) * self.gap_m + road

    @property
    def width_m(self) -> float:
        return (self.rows - 1) * self.pitch_m + self.depth_m


def _rectangles(layout: BlockLayout, x0: float, y0: float) -> Iterable[tuple[int, int, Any]]:
    """(row, table, 4x2 corners) of a block whose south-west corner is (x0, y0), rows E-W."""
    for r in range(layout.rows):
        y = y0 + r * layout.pitch_m
        x = x0
        for t in range(layout.tables):
            if layout.split_after and t == layout.split_after:
                x += layout.road_m - layout.gap_m
            yield r, t, np.array([[x, y], [x + layout.length_m, y],
                                  [x + layout.length_m, y + layout.depth_m],
                                  [x, y + layout.depth_m]])
            x += layout.length_m + layout.gap_m


def plant_document(layout: BlockLayout, *, grid: tuple[int, int] = (1, 1), road_m: float = 8.0,
                   axis_deg: float = 0.0, origin: tuple[float, float] = DEFAULT_ORIGIN,
                   skip: Iterable[tuple[int, int]] = (), name: str = "synthetic plant",
                   ) -> dict[str, Any]:
    """A GeoJSON FeatureCollection of a `grid` (columns, lines) of identical blocks,
    `road_m` apart, rows along `axis_deg` (counter-clockwise from east). Each table is a
    Polygon with `id` "B<block>-R<row>-T<table>" and properties `id`, `block`, `row`."""
    frame = EnuFrame(*origin)
    a = math.radians(axis_deg)
    rotate = np.array([[math.cos(a), math.sin(a)], [-math.sin(a), math.cos(a)]])
    skipped = set(skip)
    tables: list[tuple[str, str, str, Any]] = []
    number = 0
    for line in range(grid[1]):
        for col in range(grid[0]):
            if (col, line) in skipped:
                continue
            number += 1
            x0 = col * (layout.row_length_m + road_m)
            y0 = line * (layout.width_m + road_m)
            for r, t, corners in _rectangles(layout, x0, y0):
                block, row = f"B{number}", f"B{number}-R{r + 1}"
                tables.append((f"{row}-T{t + 1}", block, row, corners @ rotate))
    rings = frame.to_lonlat(np.concatenate([c for *_, c in tables])).reshape(-1, 4, 2)
    features = []
    for (ident, block, row, _), ring in zip(tables, rings.round(LONLAT_DECIMALS), strict=True):
        coords = [[float(lon), float(lat)] for lon, lat in ring]
        features.append({
            "type": "Feature", "id": ident,
            "properties": {"id": ident, "block": block, "row": row},
            "geometry": {"type": "Polygon", "coordinates": [[*coords, coords[0]]]},
        })
    return {"type": "FeatureCollection", "name": name, "features": features}


FIXED_TILT = BlockLayout(rows=14, tables=6, length_m=25.0, depth_m=4.0, pitch_m=9.5,
                         gap_m=1.0, split_after=3, road_m=10.0)
TRACKERS = BlockLayout(rows=28, tables=2, length_m=80.0, depth_m=2.4, pitch_m=6.5,
                       gap_m=1.0, split_after=1, road_m=8.0)
LARGE_BLOCK = BlockLayout(rows=12, tables=4, length_m=28.0, depth_m=4.0, pitch_m=10.0,
                          gap_m=1.0)


def fixed_tilt_plant(origin: tuple[float, float] = DEFAULT_ORIGIN,
                     axis_deg: float = 7.0) -> dict[str, Any]:
    """About 2 ha of fixed-tilt tables: 14 rows 9.5 m apart of six 25 m x 4 m tables, a
    10 m road crossing the rows half-way."""
    return plant_document(FIXED_TILT, axis_deg=axis_deg, origin=origin,
                          name="fixed-tilt plant, about 2 ha")


def tracker_plant(origin: tuple[float, float] = DEFAULT_ORIGIN,
                  axis_deg: float = 0.0) -> dict[str, Any]:
    """About 3 ha of single-axis trackers, 80 m x 2.4 m, 6.5 m apart, north-south, in two
    sections with an 8 m road between them. `axis_deg` turns the layout (0: N-S rows)."""
    return plant_document(TRACKERS, axis_deg=axis_deg + 90.0, origin=origin,
                          name="single-axis tracker plant, about 3 ha")


def large_plant(origin: tuple[float, float] = DEFAULT_ORIGIN,
                axis_deg: float = 4.0) -> dict[str, Any]:
    """About 50 ha: a 6 x 6 grid of fixed-tilt blocks (12 rows of four 28 m tables) with
    8 m roads between them, one block left out for the substation."""
    return plant_document(LARGE_BLOCK, grid=(6, 6), road_m=8.0, axis_deg=axis_deg,
                          origin=origin, skip=[(2, 3)], name="fixed-tilt plant, about 50 ha")


EXAMPLES = dict(zip(EXAMPLE_PLANTS, (fixed_tilt_plant, tracker_plant, large_plant), strict=True))
