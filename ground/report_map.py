"""The map picture of a mission or an auction (the paper's Figs. 2 and 4), drawn with Agg.

Routes are drawn to scale in metres east/north of the south-west corner, one colour per
drone: the planned visit order (solid, or dotted when flown tracks are given too), the flown
tracks (solid), each drone's start (triangle), failed drones (x) and unassigned waypoints
(grey rings). With a coverage layer (a coverage plan's mission) the tables are drawn
beneath, green, with the ground no accepted frame covers in red, the stretches to re-fly
(dotted black) and the footprints of rejected frames (dashed). No pyplot: a Figure with the Agg
canvas, so it is safe in any thread.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from auction.geo import LocalFrame, south_west_corner
from auction.model import sort_drones

LatLon = tuple[float, float]
Ring = Sequence[LatLon]
_NUMBERED_UP_TO = 60
TABLE_COLOUR, GAP_COLOUR, REFLY_COLOUR, REJECTED_COLOUR = "#9fd49f", "#d62728", "black", "#8c1c13"


@dataclass(frozen=True)
class CoverageLayer:
    """What a coverage plan adds to the map, as (lat, lon) rings and lines."""

    tables: Sequence[Ring] = ()
    gaps: Sequence[Ring] = ()
    rejected: Sequence[Ring] = ()
    refly: Sequence[Ring] = field(default_factory=tuple)

    def points(self) -> list[LatLon]:
        return [p for rings in (self.tables, self.gaps, self.rejected, self.refly)
                for ring in rings for p in ring]


def draw_routes(
    out: str | Path,
    waypoints: Mapping[str, LatLon],
    routes: Mapping[str, Sequence[str]],
    *,
    starts: Mapping[str, LatLon] | None = None,
    flown: Mapping[str, Sequence[LatLon]] | None = None,
    failed: Mapping[str, LatLon] | None = None,
    unassigned: Sequence[str] = (),
    title: str = "",
    coverage: CoverageLayer | None = None,
) -> Path:
    """Write the picture to `out` (PNG by its suffix) and return the path."""
    starts = starts or {}
    flown = flown or {}
    failed = failed or {}
    everything = [*waypoints.values(), *starts.values(), *failed.values(),
                  *(p for track in flown.values() for p in track),
                  *(coverage.points() if coverage is not None else [])]
    if not everything:
        raise ValueError("nothing to draw")
    lat0, lon0 = south_west_corner(everything)
    frame = LocalFrame(lat0, lon0, 0.0)

    def xy(points: Sequence[LatLon]) -> np.ndarray:
        if not points:
            return np.zeros((0, 2))
        enu = frame.to_enu([p[0] for p in points], [p[1] for p in points], [0.0] * len(points))
        return enu[:, :2]

    fig = Figure(figsize=(8.0, 7.0), dpi=120)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    colours = matplotlib.colormaps["tab20" if len(routes) > 10 else "tab10"]
    if coverage is not None:
        _draw_coverage(ax, coverage, xy)
    every = xy(list(waypoints.values()))
    ax.scatter(every[:, 0], every[:, 1], s=10, c="0.75", zorder=1)
    numbered = len(waypoints) <= _NUMBERED_UP_TO
    planned_style = ":" if flown else "-"
    for i, drone in enumerate(sort_drones(set(routes) | set(flown) | set(starts))):
        colour = colours(i % colours.N)
        route = [waypoints[w] for w in routes.get(drone, ()) if w in waypoints]
        start = [starts[drone]] if drone in starts else []
        line = xy(start + route)
        label = f"{drone} ({len(route)})"
        if len(line):
            ax.plot(line[:, 0], line[:, 1], planned_style, color=colour, lw=1.4, zorder=2,
                    label=label)
            pts = xy(route)
            ax.scatter(pts[:, 0], pts[:, 1], s=22, color=colour, zorder=3)
            if numbered:
                for k, (x, y) in enumerate(pts, start=1):
                    ax.annotate(str(k), (x, y), xytext=(3, 3), textcoords="offset points",
                                fontsize=6, color=colour)
        if start:
            s = xy(start)
            ax.scatter(s[:, 0], s[:, 1], marker="^", s=70, color=colour, edgecolor="black",
                       zorder=4)
        if drone in flown:
            track = xy(list(flown[drone]))
            ax.plot(track[:, 0], track[:, 1], "-", color=colour, lw=2.0, zorder=2,
                    label=None if len(line) else f"{drone} ({len(track)})")
        if drone in failed:
            f = xy([failed[drone]])
            ax.scatter(f[:, 0], f[:, 1], marker="x", s=120, color="black", linewidths=2.5,
                       zorder=5)
    left = xy([waypoints[w] for w in unassigned if w in waypoints])
    if len(left):
        ax.scatter(left[:, 0], left[:, 1], s=60, facecolors="none", edgecolors="0.4",
                   zorder=3, label=f"unassigned ({len(left)})")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.grid(True, lw=0.3, alpha=0.5)
    if title:
        ax.set_title(title, fontsize=10)
    ax.legend(fontsize=7, loc="best", framealpha=0.85)
    fig.tight_layout()
    target = Path(out)
    fig.savefig(target)
    return target


def _draw_coverage(ax: Any, layer: CoverageLayer, xy: Callable[[Sequence[LatLon]], np.ndarray],
                   ) -> None:
    """Tables, gaps, re-fly stretches and rejected footprints, beneath the routes."""
    def fill(rings: Sequence[Ring], label: str, **style: Any) -> None:
        for k, ring in enumerate(rings):
            pts = xy(list(ring))
            ax.fill(pts[:, 0], pts[:, 1], label=label if k == 0 else None, **style)

    fill(layer.tables, f"tables ({len(layer.tables)})", facecolor=TABLE_COLOUR,
         edgecolor="0.45", lw=0.4, zorder=0)
    fill(layer.gaps, f"not covered ({len(layer.gaps)})", facecolor=GAP_COLOUR, edgecolor="none",
         zorder=0.5)
    for k, ring in enumerate(layer.rejected):
        pts = xy(list(ring))
        ax.plot(pts[:, 0], pts[:, 1], "--", color=REJECTED_COLOUR, lw=0.8, zorder=0.6,
                label=f"rejected frames ({len(layer.rejected)})" if k == 0 else None)
    for k, line in enumerate(layer.refly):
        pts = xy(list(line))
        ax.plot(pts[:, 0], pts[:, 1], ":", color=REFLY_COLOUR, lw=2.5, zorder=4.5,
                label=f"to re-fly ({len(layer.refly)})" if k == 0 else None)
