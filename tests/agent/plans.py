"""Small coverage plans for the agent's tests: real plant geometry, planned by `survey`, turned
into a mission the way `pvswarm mission start` does (`ground.mission_plan`)."""

from __future__ import annotations

from dataclasses import replace

from agent.kb.facts import MissionSpec
from ground.mission_plan import coverage_work
from survey.camera import PRESETS, CameraModel
from survey.planner import CoveragePlan, PlanSettings, plan_coverage
from survey.plant import plant_from_geojson
from survey.synth import BlockLayout, plant_document

ORIGIN = (-5.9876, 37.4419)
RGB_640 = replace(PRESETS["thermal-640"], name="test-640", kind="rgb")
"""The thermal preset's geometry with RGB frames (what the tests' still camera serves)."""


def small_plan(rows: int = 3, tables: int = 1, length_m: float = 40.0, *,
               camera: CameraModel = RGB_640, gsd_cm: float = 3.0,
               axis_deg: float = 0.0) -> CoveragePlan:
    """A block of `rows` rows of `tables` tables, rows along `axis_deg` (counter-clockwise
    from east), planned at `gsd_cm` with `camera`."""
    layout = BlockLayout(rows=rows, tables=tables, length_m=length_m, depth_m=4.0, pitch_m=9.5)
    plant = plant_from_geojson(plant_document(layout, axis_deg=axis_deg, origin=ORIGIN))
    return plan_coverage(plant, camera, PlanSettings(gsd_m=gsd_cm / 100))


def coverage_mission(plan: CoveragePlan, name: str = "coverage test",
                     issued_at: float = 1.0) -> MissionSpec:
    work = coverage_work(plan)
    return MissionSpec.create("fleet", name, issued_at, plan.altitude_m, work.targets,
                              coverage=work.coverage)
