"""Small builders shared by the coverage tests: table features and plans of synthetic plants."""

from __future__ import annotations

import math
from typing import Any

from survey.camera import camera_preset
from survey.planner import CoveragePlan, PlanSettings, plan_coverage
from survey.plant import Plant, plant_from_geojson
from survey.synth import DEFAULT_ORIGIN, BlockLayout, plant_document

THERMAL = camera_preset("thermal-640")
METRE_IN_DEG = 1 / 111_320
OVERLAY_NOISE_M2 = 1e-4
"""Areas agree to the overlay's micrometre grid: well under a square centimetre."""


def square(lon: float, lat: float, side_m: float = 10.0) -> list[list[float]]:
    """A closed square ring about `side_m` on a side, its south-west corner at (lon, lat)."""
    dlat = side_m * METRE_IN_DEG
    dlon = dlat / math.cos(math.radians(lat))
    return [[lon, lat], [lon + dlon, lat], [lon + dlon, lat + dlat], [lon, lat + dlat],
            [lon, lat]]


def feature(ident: Any, coordinates: Any, kind: str = "Polygon",
            in_properties: bool = False) -> dict[str, Any]:
    f: dict[str, Any] = {"type": "Feature", "properties": {},
                         "geometry": {"type": kind, "coordinates": coordinates}}
    if in_properties:
        f["properties"]["id"] = ident
    elif ident is not None:
        f["id"] = ident
    return f


def collection(*features: dict[str, Any]) -> dict[str, Any]:
    return {"type": "FeatureCollection", "features": list(features)}


def small_plant(layout: BlockLayout | None = None, axis_deg: float = 0.0,
                origin: tuple[float, float] = DEFAULT_ORIGIN) -> Plant:
    layout = layout or BlockLayout(rows=3, tables=2, length_m=20.0, depth_m=4.0, pitch_m=9.0)
    return plant_from_geojson(plant_document(layout, axis_deg=axis_deg, origin=origin))


def plan_of(plant: Plant, **settings: Any) -> CoveragePlan:
    return plan_coverage(plant, THERMAL, PlanSettings(**{"gsd_m": 0.03, **settings}))
