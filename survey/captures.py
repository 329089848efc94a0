"""Capture spacing along a pass: the fewest evenly spaced frames whose footprints, shrunk
by the edge margin, cover a stretch; the same rule lays flight lines across a block."""

from __future__ import annotations

import math

ROUNDING_M = 1e-6
"""Lengths within a micrometre of a whole number of spacings count as that number."""


def even_cover(low: float, high: float, spacing: float, reach: float) -> tuple[float, int]:
    """(first centre, count) of centres `spacing` apart, centred on [low, high], such that
    every point of it lies within `reach` of a centre. Needs spacing <= 2 * reach."""
    if spacing <= 0 or reach <= 0 or spacing > 2 * reach + ROUNDING_M:
        raise ValueError(f"spacing {spacing:g} m cannot be covered with a reach of {reach:g} m")
    length = max(0.0, high - low)
    count = 1 if length <= 2 * reach else math.ceil((length - 2 * reach) / spacing
                                                    - ROUNDING_M) + 1
    first = low + length / 2 - (count - 1) * spacing / 2
    return first, count
