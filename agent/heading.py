"""The compass heading each leg is flown at (sans-IO): a constant, row-aligned heading, as
inspection practice asks (the image's edges parallel to the rows, no yaw at a row's end).

A pass is flown at its planned heading (start to end, the rows' direction) whichever way it
is flown; a point of a panel row at the row's heading, the bearing from the row's first to
its last point folded into [0, 180) (a row is a line: either way along it is the same
heading, so the drone flies the row back without turning). A point with no row, or a row
of one point, leaves the heading to the autopilot. `[flight] heading_offset_deg` is added
to both (90: the image's long side along the rows instead of across).
"""

from __future__ import annotations

import math
from collections.abc import Iterable

from agent.kb.facts import Target
from survey.geo import EnuFrame

MIN_ROW_LENGTH_M = 1.0
"""A row shorter than this between its end points has no direction."""
HALF_TURN_DEG = 180.0


def flown_heading(heading_deg: float, offset_deg: float) -> float:
    """`heading_deg` turned by the configured offset, in [0, 360)."""
    return (heading_deg + offset_deg) % 360.0


def row_headings(waypoints: Iterable[Target]) -> dict[str, float]:
    """The heading of each panel row with a direction: its first to its last point, in
    [0, 180)."""
    ends: dict[str, tuple[Target, Target]] = {}
    for w in waypoints:
        if w.row:
            first = ends[w.row][0] if w.row in ends else w
            ends[w.row] = (first, w)
    headings: dict[str, float] = {}
    for row, (first, last) in ends.items():
        east, north = EnuFrame(first.lon, first.lat).to_enu([[last.lon, last.lat]])[0]
        if math.hypot(east, north) >= MIN_ROW_LENGTH_M:
            headings[row] = math.degrees(math.atan2(east, north)) % HALF_TURN_DEG
    return headings
