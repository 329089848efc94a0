"""Generated plant layouts as table polygons in ENU metres, for the view renderer's tests
and benchmarks (field practice: fixed-tilt tables of 2 modules in portrait, about 4 m deep
and 20–35 m long, rows 8–11 m apart, running east–west; single-axis trackers of 1 module
in portrait, about 2.4 m wide and 60–100 m long, 5.5–7 m apart, running north–south).
Blocks of rows are separated by service roads, and one road crosses the rows."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

Layout = Literal["fixed-tilt", "tracker"]
Polygon = NDArray[np.float64]

MODULE_PITCH_M = 1.02   # one module's short side and its gap, along a row
PLANT_EXTENT_M = 140.0  # about 2 ha
ROWS_PER_BLOCK = (8, 14)  # rows between two service roads parallel to them
ROAD_M = (5.0, 8.0)       # width of a service road (along or across the rows)


@dataclass(frozen=True)
class Plant:
    """Table polygons (each 4×2 ENU metres) and the rows' direction (degrees clockwise
    from north), the heading a flight line along the rows has."""

    layout: Layout
    tables: tuple[Polygon, ...]
    row_heading_deg: float


def _rectangle(centre: NDArray[np.float64], along: NDArray[np.float64], length: float,
               depth: float) -> Polygon:
    across = np.array([-along[1], along[0]])
    half_l, half_d = along * length / 2.0, across * depth / 2.0
    return np.array([centre - half_l - half_d, centre + half_l - half_d,
                     centre + half_l + half_d, centre - half_l + half_d])


def _rows(rng: np.random.Generator, *, extent: float, heading_deg: float, depth: float,
          pitch: float, lengths: tuple[float, float], gap: tuple[float, float],
          ) -> list[Polygon]:
    """Rows of tables filling a square plant centred on the ENU origin, the rows running
    at `heading_deg`; each table a whole number of modules long, the last of a row cut to
    what is left (at least a third of the shortest table)."""
    heading = math.radians(heading_deg)
    along = np.array([math.sin(heading), math.cos(heading)])
    across = np.array([-along[1], along[0]])
    half = extent / 2.0
    # a road across the rows splits every row at the same place
    cross_road = float(rng.uniform(-0.3, 0.3)) * extent
    cross_width = float(rng.uniform(*ROAD_M))
    tables = []
    offset, rows_left = -half, int(rng.integers(*ROWS_PER_BLOCK))
    while offset < half:
        for start, end in ((-half, cross_road - cross_width / 2.0),
                           (cross_road + cross_width / 2.0, half)):
            position = start + float(rng.uniform(0.0, gap[1]))
            while True:
                room = end - position
                modules = math.floor(min(float(rng.uniform(*lengths)), room) / MODULE_PITCH_M)
                length = modules * MODULE_PITCH_M
                if length > room or length < lengths[0] / 3.0:
                    break
                centre = along * (position + length / 2.0) + across * offset
                tables.append(_rectangle(centre, along, length, depth))
                position += length + float(rng.uniform(*gap))
        rows_left -= 1
        offset += pitch
        if rows_left == 0:  # a service road parallel to the rows
            offset += float(rng.uniform(*ROAD_M))
            rows_left = int(rng.integers(*ROWS_PER_BLOCK))
    return tables


def fixed_tilt(rng: np.random.Generator, extent_m: float = PLANT_EXTENT_M) -> Plant:
    """Fixed-tilt tables, 2 in portrait, in east–west rows (a few degrees off true)."""
    heading = 90.0 + float(rng.uniform(-8.0, 8.0))
    tables = _rows(rng, extent=extent_m, heading_deg=heading, depth=4.02,
                   pitch=float(rng.uniform(8.0, 11.0)), lengths=(20.0, 35.0), gap=(0.5, 1.5))
    return Plant("fixed-tilt", tuple(tables), heading)


def tracker(rng: np.random.Generator, extent_m: float = PLANT_EXTENT_M) -> Plant:
    """Single-axis trackers, 1 in portrait, in north–south rows."""
    heading = float(rng.uniform(-8.0, 8.0))
    tables = _rows(rng, extent=extent_m, heading_deg=heading,
                   depth=float(rng.uniform(2.3, 2.5)), pitch=float(rng.uniform(5.5, 7.0)),
                   lengths=(60.0, 100.0), gap=(1.0, 3.0))
    return Plant("tracker", tuple(tables), heading)


def random_plant(rng: np.random.Generator, extent_m: float = PLANT_EXTENT_M) -> Plant:
    """A fixed-tilt or a tracker plant, equally likely."""
    return fixed_tilt(rng, extent_m) if rng.random() < 0.5 else tracker(rng, extent_m)
