"""What of the plant the view draws besides the waypoints: tables, passes, footprints, gaps and
area coverage. A mission of points has none of them; a coverage plan in the mission state has
them all, and a `PlantSource` turns that state into these layers (the page draws whatever is
not empty, and falls back to points and routes)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from agent.kb.state import MissionState
from ground.web.schema import CoverageDoc, FootprintDoc, GapDoc, PassDoc, TableDoc


@dataclass(frozen=True)
class PlantLayers:
    tables: tuple[TableDoc, ...] = ()
    passes: tuple[PassDoc, ...] = ()
    footprints: tuple[FootprintDoc, ...] = ()
    gaps: tuple[GapDoc, ...] = ()
    coverage: CoverageDoc | None = None
    """Area coverage; None: judged by points (inspected waypoints over all)."""


PlantSource = Callable[[MissionState], PlantLayers]
"""Called whenever the mission state changed; must be cheap or cache by the state's digest."""


def points_only(_state: MissionState) -> PlantLayers:
    """The source for missions of points: no layer beyond the waypoints."""
    return PlantLayers()
