"""What of the plant the view draws besides the waypoints: tables, passes, footprints, gaps and
area coverage. A mission of points has none of them. A `PlantSource` turns the mission state
(and the work items' statuses the view computed from it) into these layers; the page draws
whatever is not empty, and falls back to points and routes.

`plan_layers` is the source for a coverage plan file (`pvswarm plan`) the operator holds: its
tables, and its passes, each in the state of the mission's work item of the same id (a pass
the mission does not know is shown to do).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from agent.kb.state import MissionState, WaypointState, WaypointStatus
from ground.web.schema import CoverageDoc, FootprintDoc, GapDoc, LonLat, PassDoc, TableDoc
from survey.planner import CoveragePlan


@dataclass(frozen=True)
class PlantLayers:
    tables: tuple[TableDoc, ...] = ()
    passes: tuple[PassDoc, ...] = ()
    footprints: tuple[FootprintDoc, ...] = ()
    gaps: tuple[GapDoc, ...] = ()
    coverage: CoverageDoc | None = None
    """Area coverage; None: judged by points (inspected waypoints over all)."""


PlantSource = Callable[[MissionState, Mapping[str, WaypointStatus]], PlantLayers]
"""Called whenever the mission state changed (with every work item's status by id)."""


def points_only(_state: MissionState, _statuses: Mapping[str, WaypointStatus]) -> PlantLayers:
    """The source for missions of points: no layer beyond the waypoints."""
    return PlantLayers()


def plan_layers(plan: CoveragePlan) -> PlantSource:
    """The tables and passes of `plan`, passes in the state of the mission's work items."""
    tables = tuple(TableDoc(id=t.id, ring=ring)
                   for t in plan.targets for ring in _outer_rings(t.lonlat))
    lines = tuple((p.id, plan.pass_ends_lonlat(p)) for p in plan.passes)

    def layers(_state: MissionState, statuses: Mapping[str, WaypointStatus]) -> PlantLayers:
        passes = []
        for pass_id, line in lines:
            status = statuses.get(pass_id)
            passes.append(PassDoc(
                id=pass_id, line=line,
                state=status.state.value if status else WaypointState.UNASSIGNED.value,
                drone_id=status.drone_id if status else None))
        return PlantLayers(tables=tables, passes=tuple(passes))

    return layers


def _outer_rings(geometry: Any) -> list[tuple[LonLat, ...]]:
    """The outer ring of each polygon of a shapely Polygon or MultiPolygon."""
    polygons = getattr(geometry, "geoms", [geometry])
    return [tuple((float(x), float(y)) for x, y in p.exterior.coords) for p in polygons]
