"""Passes, the fleet's unit of work: straight stretches of a flight line, flown at one
altitude, speed and heading with a capture every `capture_spacing_m`, enterable from either
end. A line is cut into separate passes wherever no table lies in its band for more than
`max_gap_m` (a road, a gap between blocks): the fleet does not fly it for nothing.

Each capture is responsible for a cell of ground: its stretch along the pass (half-way to
its neighbours, `reach_m` beyond the pass's ends) times the line's band across. The cells
of a plan cover every table and each lies inside its capture's footprint with a margin,
which is what lets `survey.accounting` turn uncovered ground into re-fly stretches.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray

from survey.captures import even_cover
from survey.layout import BlockFrame, Line
from survey.limits import MAX_ID_CHARS
from survey.rows import Block, normalise_axis

REFLY_SEPARATOR = "~"
REFLY_DIGEST_CHARS = 10


@dataclass(frozen=True)
class Pass:
    """One pass in the plan's ENU metres: captures at `start + k * capture_spacing_m` along
    the direction start→end, k = 0..captures-1 (the last one is `end`). `heading_deg` is the
    compass heading of start→end (row-aligned); flown end→start the footprints are the same.
    `band_m` is the ground it answers for across the line (signed offsets, positive to the
    left of start→end), `reach_m` how far its end cells reach before the first and past the
    last capture. `targets` are the ids of the tables its cells hold."""

    id: str
    start: tuple[float, float]
    end: tuple[float, float]
    altitude_m: float
    speed_m_s: float
    heading_deg: float
    capture_spacing_m: float
    captures: int
    band_m: tuple[float, float]
    reach_m: tuple[float, float]
    targets: tuple[str, ...]

    @property
    def length_m(self) -> float:
        return math.dist(self.start, self.end)

    @property
    def direction(self) -> NDArray[np.float64]:
        """Unit (east, north) vector of start→end (from the heading for a single capture)."""
        length = self.length_m
        if length > 0.0:
            unit: NDArray[np.float64] = (np.asarray(self.end) - np.asarray(self.start)) / length
            return unit
        h = math.radians(self.heading_deg)
        return np.array([math.sin(h), math.cos(h)])

    def capture_points(self) -> NDArray[np.float64]:
        """(captures, 2) ENU positions of the planned captures, in order from `start`."""
        k = np.arange(self.captures, dtype=np.float64)[:, None]
        points: NDArray[np.float64] = np.asarray(self.start) + k * self.capture_spacing_m \
            * self.direction
        return points

    def cells(self) -> Any:
        """Shapely array of each capture's cell of responsibility (ENU polygons)."""
        n, d = self.captures, self.capture_spacing_m
        before = np.full(n, d / 2)
        after = np.full(n, d / 2)
        before[0], after[-1] = self.reach_m
        along = self.direction
        left = np.array([-along[1], along[0]])
        centres = self.capture_points()
        lo, hi = self.band_m
        corners = np.stack([centres - before[:, None] * along + lo * left,
                            centres + after[:, None] * along + lo * left,
                            centres + after[:, None] * along + hi * left,
                            centres - before[:, None] * along + hi * left], axis=1)
        return shapely.polygons(corners)

    def stretch(self, first: int, last: int, ident: str) -> Pass:
        """The sub-pass of captures first..last (same cells), named `ident`."""
        if not 0 <= first <= last < self.captures:
            raise ValueError(f"captures {first}..{last} are not in pass {self.id} "
                             f"(0..{self.captures - 1})")
        step = self.capture_spacing_m * self.direction
        start = np.asarray(self.start) + first * step
        end = np.asarray(self.start) + last * step
        half = self.capture_spacing_m / 2
        reach = (self.reach_m[0] if first == 0 else half,
                 self.reach_m[1] if last == self.captures - 1 else half)
        return replace(self, id=ident, start=(float(start[0]), float(start[1])),
                       end=(float(end[0]), float(end[1])), captures=last - first + 1,
                       reach_m=reach)


def refly_id(parent: str, first_capture: int) -> str:
    """`<parent>~<k>` for the stretch of `parent` starting at capture k, kept within the
    fleet's id limit (a long chain of re-flies is shortened to a digest of the full id)."""
    ident = f"{parent}{REFLY_SEPARATOR}{first_capture}"
    if len(ident) <= MAX_ID_CHARS:
        return ident
    root = parent.split(REFLY_SEPARATOR, 1)[0]
    digest = hashlib.sha256(ident.encode()).hexdigest()[:REFLY_DIGEST_CHARS]
    short = f"{root}{REFLY_SEPARATOR}{digest}"
    return short if len(short) <= MAX_ID_CHARS else digest


def compass_heading(axis_deg: float) -> float:
    """Compass heading (clockwise from north, [0, 360)) of the direction `axis_deg`
    (counter-clockwise from east)."""
    return (90.0 - axis_deg) % 360.0


def axis_of_heading(heading_deg: float) -> float:
    """The undirected axis (counter-clockwise from east, (-90, 90]) of a compass heading."""
    return normalise_axis(90.0 - heading_deg)


@dataclass(frozen=True)
class PassGeometry:
    """What a line's passes share (from the camera, the GSD and the overlaps)."""

    altitude_m: float
    speed_m_s: float
    capture_spacing_m: float
    along_reach_m: float
    max_gap_m: float


def _intervals(line: Line, local: Sequence[Any], ids: Sequence[str],
               bounds: NDArray[np.float64]) -> list[tuple[float, float, set[str]]]:
    lo, hi = line.v + line.band[0], line.v + line.band[1]
    candidates = np.flatnonzero((bounds[:, 3] > lo) & (bounds[:, 1] < hi))
    if len(candidates) == 0:
        return []
    pieces = shapely.clip_by_rect(np.asarray(local, dtype=object)[candidates],
                                  float(bounds[:, 0].min()) - 1.0, lo,
                                  float(bounds[:, 2].max()) + 1.0, hi)
    areas = shapely.area(pieces)
    spans = [(float(b[0]), float(b[2]), ids[int(c)]) for b, c, a in zip(
        shapely.bounds(pieces), candidates, areas, strict=True) if a > 0.0]
    spans.sort()
    merged: list[tuple[float, float, set[str]]] = []
    for u0, u1, ident in spans:
        if merged and u0 - merged[-1][1] <= 0:
            last = merged[-1]
            merged[-1] = (last[0], max(last[1], u1), last[2] | {ident})
        else:
            merged.append((u0, u1, {ident}))
    return merged


def _bridged(intervals: list[tuple[float, float, set[str]]],
             max_gap_m: float) -> list[tuple[float, float, set[str]]]:
    out: list[tuple[float, float, set[str]]] = []
    for u0, u1, ids in intervals:
        if out and u0 - out[-1][1] <= max_gap_m:
            last = out[-1]
            out[-1] = (last[0], max(last[1], u1), last[2] | ids)
        else:
            out.append((u0, u1, set(ids)))
    return out


def block_passes(block: Block, frame: BlockFrame, lines: Sequence[Line], local: Sequence[Any],
                 geometry: PassGeometry) -> list[Pass]:
    """The passes of a block's lines: each line's stretches over tables, gaps up to
    `max_gap_m` bridged, with evenly spaced captures covering each stretch."""
    ids = [t.target_id for t in block.tables]
    bounds = shapely.bounds(np.asarray(local, dtype=object))
    heading = compass_heading(block.axis_deg)
    d, reach = geometry.capture_spacing_m, geometry.along_reach_m
    passes = []
    for line in lines:
        stretches = _bridged(_intervals(line, local, ids, bounds), geometry.max_gap_m)
        for k, (u0, u1, targets) in enumerate(stretches, start=1):
            first, count = even_cover(u0, u1, d, reach)
            ends = frame.to_enu(np.array([[first, line.v], [first + (count - 1) * d, line.v]]))
            passes.append(Pass(
                id=f"{block.id}-L{line.index}-P{k}",
                start=(float(ends[0, 0]), float(ends[0, 1])),
                end=(float(ends[1, 0]), float(ends[1, 1])),
                altitude_m=geometry.altitude_m, speed_m_s=geometry.speed_m_s,
                heading_deg=heading, capture_spacing_m=d, captures=count,
                band_m=line.band, reach_m=(reach, reach), targets=tuple(sorted(targets))))
    return passes
