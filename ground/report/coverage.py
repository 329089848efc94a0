"""Coverage recomputed from the captures' sidecars alone: the accepted frames' `footprint`
rings against the plan's targets (`survey.accounting.measure`), the worst GSD among them,
and what is left as re-fly stretches of passes (`survey.accounting.gaps`). This is the one
function both the field report and the simulation's summary use, so the two agree."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from ground.report.captures import Capture, Problem
from survey.accounting import Coverage, Gaps, gaps, measure
from survey.footprints import LONLAT_DECIMALS, polygon_from_ring
from survey.planner import CoveragePlan

FRACTION_DECIMALS = 6
AREA_DECIMALS = 4
CM_PER_M = 100.0


@dataclass(frozen=True)
class CoverageResult:
    """The coverage of a plan's targets by the accepted frames that have a footprint."""

    plan: CoveragePlan
    coverage: Coverage
    gaps: Gaps
    frames_counted: int
    problems: tuple[Problem, ...]

    def uncovered_lonlat(self) -> dict[str, Any]:
        """Target id → its uncovered part as a shapely geometry in (lon, lat)."""
        return {target: self.plan.frame.geometry_to_lonlat(part)
                for target, part in self.coverage.uncovered.items()}

    def refly_lonlat(self) -> list[dict[str, Any]]:
        """The re-fly stretches: id, ends [lon, lat], captures, length and targets."""
        stretches = []
        for p in self.gaps.passes:
            start, end = self.plan.pass_ends_lonlat(p)
            stretches.append({
                "id": p.id,
                "start": [round(v, LONLAT_DECIMALS) for v in start],
                "end": [round(v, LONLAT_DECIMALS) for v in end],
                "captures": p.captures, "length_m": round(p.length_m, 2),
                "targets": list(p.targets),
            })
        return stretches

    def summary(self) -> dict[str, Any]:
        """coverage_fraction, uncovered_m2, target_area_m2, gsd_cm_max, the frames counted,
        refly_segments and where the gaps are."""
        worst = self.coverage.gsd_m_max
        return {
            "coverage_fraction": round(self.coverage.fraction, FRACTION_DECIMALS),
            "uncovered_m2": round(self.coverage.uncovered_m2, AREA_DECIMALS),
            "target_area_m2": round(self.coverage.target_area_m2, AREA_DECIMALS),
            "gsd_cm_max": None if worst is None else round(worst * CM_PER_M, 3),
            "frames_counted": self.frames_counted,
            "frames_over_targets": self.coverage.frames_over_targets,
            "refly_segments": len(self.gaps.passes),
            "unattributed_m2": round(self.gaps.unattributed_m2, AREA_DECIMALS),
            "gaps": self.refly_lonlat(),
            "uncovered_targets": sorted(self.coverage.uncovered),
        }


def measure_captures(plan: CoveragePlan, captures: Sequence[Capture]) -> CoverageResult:
    """Coverage of `plan`'s targets by the accepted, present frames among `captures` that
    carry a footprint. A footprint that is not a simple polygon is a problem, not counted."""
    prints: list[Any] = []
    gsd_m: list[float] = []
    all_gsd = True
    problems: list[Problem] = []
    for capture in captures:
        sidecar = capture.sidecar
        if not (capture.usable and sidecar.ok and sidecar.footprint is not None):
            continue
        try:
            polygon = polygon_from_ring(plan.frame, [list(p) for p in sidecar.footprint])
        except ValueError as exc:
            problems.append(Problem(str(capture.sidecar_path.name),
                                    f"footprint: {exc}: not counted"))
            continue
        prints.append(polygon)
        if sidecar.gsd_cm is None:
            all_gsd = False
        else:
            gsd_m.append(sidecar.gsd_cm / CM_PER_M)
    covered = measure(plan.targets, prints, gsd_m if all_gsd and prints else None)
    return CoverageResult(plan, covered, gaps(plan.passes, covered), len(prints),
                          tuple(problems))

