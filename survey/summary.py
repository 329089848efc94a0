"""The figures an operator reads about a plan (`pvswarm plan --json` prints them), including
its planned coverage: the fraction of the targets' area inside at least one planned
footprint, which a sound plan has at 1.0."""

from __future__ import annotations

from typing import Any

from survey.accounting import measure
from survey.footprints import plan_footprints
from survey.planner import CoveragePlan

FRACTION_DECIMALS = 6
METRE_DECIMALS = 3


def plan_summary(plan: CoveragePlan) -> dict[str, Any]:
    """altitude, GSD, footprint [along, across], speed and its limit, passes, their total
    length, captures, planned coverage and the time spent on the passes."""
    footprints = plan_footprints(plan.camera, plan.passes)
    covered = measure(plan.targets, footprints)
    length = sum(p.length_m for p in plan.passes)
    along, across = plan.footprint_m
    r = METRE_DECIMALS
    return {
        "camera": plan.camera.name,
        "altitude_m": round(plan.altitude_m, r),
        "gsd_cm": round(plan.settings.gsd_m * 100, r),
        "footprint_m": [round(along, r), round(across, r)],
        "front_overlap": plan.settings.front_overlap,
        "side_overlap": plan.settings.side_overlap,
        "speed_m_s": round(plan.speed_m_s, r),
        "speed_limited_by": plan.speed_limited_by,
        "blur_limit_m_s": round(plan.blur_limit_m_s, r),
        "line_spacing_m": round(plan.line_spacing_m, r),
        "capture_spacing_m": round(plan.capture_spacing_m, r),
        "targets": len(plan.targets),
        "target_area_m2": round(covered.target_area_m2, 1),
        "passes": len(plan.passes),
        "pass_length_m": round(length, 1),
        "captures_planned": int(sum(p.captures for p in plan.passes)),
        "planned_coverage": round(covered.fraction, FRACTION_DECIMALS),
        "uncovered_m2": round(covered.uncovered_m2, 4),
        "pass_time_s": round(length / plan.speed_m_s, 1),
    }
