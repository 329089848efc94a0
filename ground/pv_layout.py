"""PV-plant-like layouts for simulation and benchmarks: blocks of parallel panel rows.

A plant is a grid of blocks separated by service roads; a block holds evenly spaced rows;
each row is one waypoint at its centre. Row pitch, row length, rows per block, road width and
the plant's orientation come from the seed, so every seed is a different, plausible plant.
"""

from __future__ import annotations

import math
import random

import numpy as np

from agent.kb.facts import Target
from auction.geo import LocalFrame

DEFAULT_ORIGIN = (37.4419, -5.9876)


def pv_plant_layout(
    m: int, seed: int = 0, origin: tuple[float, float] = DEFAULT_ORIGIN
) -> list[Target]:
    """`m` row waypoints of a plant whose south-west corner is near `origin`."""
    if m < 0:
        raise ValueError("the number of waypoints must be >= 0")
    rng = random.Random(seed)
    pitch = rng.uniform(6.0, 9.0)
    row_len = rng.uniform(40.0, 90.0)
    rows_per_block = rng.randint(8, 14)
    road = rng.uniform(8.0, 15.0)
    block_w, block_h = row_len + road, rows_per_block * pitch + road
    blocks = max(1, math.ceil(m / rows_per_block))
    cols = max(1, round(math.sqrt(blocks * block_h / block_w)))
    heading = math.radians(rng.uniform(-12.0, 12.0))
    cos, sin = math.cos(heading), math.sin(heading)
    points: list[tuple[str, float, float]] = []
    for b in range(blocks):
        col, line = b % cols, b // cols
        for r in range(rows_per_block):
            if len(points) == m:
                break
            x = col * block_w + row_len / 2
            y = line * block_h + r * pitch
            points.append((f"B{b + 1}-R{r + 1}", x * cos - y * sin, x * sin + y * cos))
    if not points:
        return []
    east = np.array([p[1] for p in points])
    north = np.array([p[2] for p in points])
    enu = np.column_stack([east - east.min(), north - north.min(), np.zeros(len(points))])
    geo = LocalFrame(origin[0], origin[1], 0.0).to_geodetic(enu)
    return [Target(pid, float(lat), float(lon)) for (pid, _, _), (lat, lon, _)
            in zip(points, geo, strict=True)]
