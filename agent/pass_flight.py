"""One flight of one pass, sans-IO: where to fly, where to shoot, and what the frames covered.

A flight flies the stretch still to do (first to last uncovered capture) in the direction the
rule gives from where the drone is (`agent.work.enters_by_end`): to a run-up point `RUN_UP_M`
before the entry capture, then along the pass to `RUN_OUT_M` beyond the exit capture, at the
pass's constant heading whichever way it is flown (never a yaw at a row end), shooting when
the distance flown along the pass reaches each planned capture. Each accepted frame's
footprint joins the flight's union; the cells of the pass inside it are what the flight
covered. The flight restates that as a `CoverageFact` every `PUBLISH_EVERY` frames and at its
end; a flight that reaches its end with cells of its stretch still uncovered is an attempt
that failed, reported with the frames' reasons (`gap_reasons`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from agent.coverage import PlanGeometry, to_ranges
from agent.kb.facts import CoverageFact
from agent.work import RUN_OUT_M, RUN_UP_M
from survey.footprints import polygon_from_ring

PUBLISH_EVERY = 5
"""Frames scored between two restatements of a flight's coverage."""
MAX_REASONS = 5
"""Distinct reasons, and uncovered stretches, a failed attempt reports at most."""
OFF_TRACK = "off track: an accepted frame does not cover its cell"
NO_FRAME = "no frame: the capture was not taken or not scored"


@dataclass
class PassFlight:
    """A flight of pass `pass_id` over captures `first..last`, entered by `last` when
    `reverse`. `order` holds the captures in the order they are passed."""

    geometry: PlanGeometry
    pass_id: str
    drone_id: str
    flight_id: str
    first: int
    last: int
    reverse: bool
    footprints: list[Any] = field(default_factory=list)
    accepted: set[int] = field(default_factory=set)
    rejected: dict[int, tuple[str, ...]] = field(default_factory=dict)
    covered: set[int] = field(default_factory=set)
    seq: int = 0
    scored: int = 0
    published_scored: int = 0

    def __post_init__(self) -> None:
        planned = self.geometry.passes[self.pass_id]
        points = planned.capture_points()
        self.order = list(range(self.last, self.first - 1, -1) if self.reverse
                          else range(self.first, self.last + 1))
        entry, exit_ = points[self.order[0]], points[self.order[-1]]
        self._unit = np.asarray(planned.direction) * (-1.0 if self.reverse else 1.0)
        self._entry = np.asarray(entry)
        self.run_up = self._entry - RUN_UP_M * self._unit
        self.leg_end = np.asarray(exit_) + RUN_OUT_M * self._unit
        self.along_of = {k: float(np.dot(points[k] - self._entry, self._unit))
                         for k in self.order}
        self.heading_deg = planned.heading_deg
        self.speed_m_s = planned.speed_m_s
        self.altitude_m = planned.altitude_m
        self.leg_m = float(np.linalg.norm(self.leg_end - self.run_up))

    def along(self, east_north: Sequence[float] | np.ndarray) -> float:
        """Metres flown along the pass from its entry capture (negative before it)."""
        return float(np.dot(np.asarray(east_north) - self._entry, self._unit))

    def off_line_m(self, east_north: Sequence[float] | np.ndarray) -> float:
        """Metres from the pass's line, across."""
        offset = np.asarray(east_north) - self._entry
        return float(abs(offset[0] * self._unit[1] - offset[1] * self._unit[0]))

    def due(self, along_m: float, shot: set[int]) -> list[int]:
        """Captures the drone has reached and not shot yet, in order."""
        return [k for k in self.order if k not in shot and self.along_of[k] <= along_m]

    # -- outcomes ---------------------------------------------------------------------------

    def record(self, capture: int, ok: bool, reasons: Sequence[str],
               footprint: list[list[float]] | None) -> bool:
        """One scored frame; True when the covered cells grew."""
        self.scored += 1
        if not ok:
            self.rejected[capture] = tuple(reasons)
            return False
        self.accepted.add(capture)
        if footprint is None:
            return False
        try:
            self.footprints.append(polygon_from_ring(self.geometry.frame, footprint))
        except ValueError:
            return False
        now = set(self.geometry.covered(self.pass_id, self.footprints))
        grown = not now <= self.covered
        self.covered |= now
        return grown

    def publish_due(self) -> bool:
        return self.scored - self.published_scored >= PUBLISH_EVERY

    def fact(self, at: float) -> CoverageFact:
        """The flight's coverage so far, as its next restatement."""
        self.seq += 1
        self.published_scored = self.scored
        return CoverageFact(self.pass_id, self.drone_id, self.flight_id, self.seq, at,
                            to_ranges(self.covered), to_ranges(self.accepted))

    def gaps(self, covered_elsewhere: frozenset[int], flown: set[int]) -> list[int]:
        """Cells of the stretch, among those the flight passed (`flown` captures), that
        neither this flight nor any other covers."""
        return [k for k in self.order
                if k in flown and k not in self.covered and k not in covered_elsewhere]

    def gap_reasons(self, gaps: Sequence[int]) -> tuple[str, ...]:
        """Why the gaps are there (each frame's rejection, off track, or no frame, at most
        MAX_REASONS of them), then where: each uncovered stretch's cells and the [lon, lat]
        of its first and last capture."""
        reasons: dict[str, None] = {}
        for k in gaps:
            if k in self.rejected:
                for reason in self.rejected[k] or ("rejected",):
                    reasons[reason] = None
            elif k in self.accepted:
                reasons[OFF_TRACK] = None
            else:
                reasons[NO_FRAME] = None
        points = self.geometry.capture_points(self.pass_id)
        where = []
        for first, last in to_ranges(gaps)[:MAX_REASONS]:
            (lat0, lon0), (lat1, lon1) = (self.geometry.lat_lon(points[first]),
                                          self.geometry.lat_lon(points[last]))
            cells = f"{first}" if first == last else f"{first}-{last}"
            where.append(f"cells {cells} of {self.pass_id} not covered: "
                         f"[{lon0:.7f}, {lat0:.7f}] to [{lon1:.7f}, {lat1:.7f}]")
        return (*list(reasons)[:MAX_REASONS], *where)


def heading_error_deg(a: float, b: float) -> float:
    """|a - b| on the compass, degrees."""
    if not (math.isfinite(a) and math.isfinite(b)):
        return math.inf
    return abs((a - b + 180.0) % 360.0 - 180.0)
