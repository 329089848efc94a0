"""The mission report folder, built from capture sidecars alone, so a crew can run it in
the field on the capture folders collected from the drones and the simulation writes the
same one.

* `report.json`: the summary (`MissionReport.summary`); `report.txt`: the same for a
  person (counts, coverage, conditions, warnings, problems);
* `footprints.geojson`, `footprints.kml`: every frame's footprint, accepted or rejected
  with its reasons (with a plan, also the gaps and the stretches to re-fly);
* `routes.geojson`, `routes.kml`: each drone's route through its captures, and a point per
  capture;
* `geo.txt`: OpenDroneMap's image geolocation file for the accepted frames;
* `pv-hawk/<drone>/splitted/`: PV-Hawk's layout of the accepted thermal frames;
* `map.png`: the routes, and with a plan the tables, the gaps and the rejected frames.
"""

from __future__ import annotations

import json
import os
import secrets
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ground.report.captures import CaptureSet, Problem, load_captures
from ground.report.conditions import Conditions, mission_conditions
from ground.report.coverage import CoverageResult, measure_captures
from ground.report.kml import to_kml
from ground.report.layers import footprint_features, gap_features, route_features, to_geojson
from ground.report.odm import geo_lines
from ground.report.pvhawk import write_pvhawk
from ground.report_map import CoverageLayer, draw_routes
from survey.planner import CoveragePlan

PVHAWK_FOLDER = "pv-hawk"
MAX_PROBLEMS_PRINTED = 20


@dataclass
class MissionReport:
    """What was written, and the summary."""

    out: Path
    captures: CaptureSet
    coverage: CoverageResult | None
    conditions: Conditions | None
    summary: dict[str, Any] = field(default_factory=dict)
    problems: list[Problem] = field(default_factory=list)

    def coverage_layer(self) -> CoverageLayer | None:
        """The map's coverage layer: tables, gaps, re-fly stretches, rejected footprints."""
        if self.coverage is None:
            return None

        def rings(geometry: Any) -> list[list[tuple[float, float]]]:
            parts = getattr(geometry, "geoms", [geometry])
            return [[(lat, lon) for lon, lat in part.exterior.coords] for part in parts
                    if hasattr(part, "exterior")]

        tables = [r for t in self.coverage.plan.targets for r in rings(t.lonlat)]
        gaps = [r for part in self.coverage.uncovered_lonlat().values() for r in rings(part)]
        rejected = [[(lat, lon) for lon, lat in c.sidecar.footprint]
                    for c in self.captures.captures
                    if not c.sidecar.ok and c.sidecar.footprint is not None]
        refly = [[(s["start"][1], s["start"][0]), (s["end"][1], s["end"][0])]
                 for s in self.coverage.refly_lonlat()]
        return CoverageLayer(tables=tables, gaps=gaps, rejected=rejected, refly=refly)


def _write_text(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")
    try:
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
    except OSError:
        tmp.unlink(missing_ok=True)
        raise


def _counts(captures: CaptureSet) -> dict[str, Any]:
    usable = captures.usable
    kinds = sorted({k for c in usable if (k := c.sidecar.frame_kind) is not None})
    return {
        "captures": len(captures.captures),
        "captures_accepted": sum(1 for c in usable if c.sidecar.ok),
        "captures_rejected": sum(1 for c in usable if not c.sidecar.ok),
        "frames_missing": sum(1 for c in captures.captures if not c.usable),
        "frames_without_footprint": sum(1 for c in usable if c.sidecar.footprint is None),
        "drones": sorted(captures.by_drone()),
        "missions": sorted({m for c in captures.captures if (m := c.sidecar.mission_id)}),
        "kinds": kinds,
        "rejections": {c.sidecar.capture_id: list(c.sidecar.reasons)
                       for c in usable if not c.sidecar.ok},
    }


def _text(summary: dict[str, Any], conditions: Conditions | None) -> str:
    lines = [f"captures: {summary['captures']} ({summary['captures_accepted']} accepted, "
             f"{summary['captures_rejected']} rejected, {summary['frames_missing']} frames "
             f"missing) from {len(summary['drones'])} drone(s)"]
    if summary.get("coverage_fraction") is not None:
        lines.append(f"coverage: {summary['coverage_fraction'] * 100:.4f}% of "
                     f"{summary['target_area_m2']:.1f} m² of tables, {summary['uncovered_m2']:.2f}"
                     f" m² uncovered, worst GSD {summary['gsd_cm_max']} cm/px, "
                     f"{summary['refly_segments']} stretch(es) to re-fly")
    lines += (conditions or Conditions()).lines()
    lines += [f"warning: {w}" for w in summary["warnings"]]
    problems = summary["problems"]
    lines += [f"problem: {p['file']}: {p['reason']}" for p in problems[:MAX_PROBLEMS_PRINTED]]
    if len(problems) > MAX_PROBLEMS_PRINTED:
        lines.append(f"... and {len(problems) - MAX_PROBLEMS_PRINTED} more problems "
                     "(report.json lists them all)")
    return "\n".join(lines) + "\n"


def write_report(captures_dir: Path, out: Path, *, plan: CoveragePlan | None = None,
                 conditions: Conditions | None = None, draw_map: bool = True) -> MissionReport:
    """Read every sidecar under `captures_dir` and write the report folder `out` (see the
    module's list). A bad sidecar, a missing frame, a frame without footprint (when coverage
    is asked for) is a problem listed with its file and reason; the report goes on.
    `draw_map=False` leaves map.png to the caller (the simulation draws its planned routes
    over `coverage_layer()`)."""
    out.mkdir(parents=True, exist_ok=True)
    captures = load_captures(captures_dir, skip=out)
    problems = list(captures.problems)
    recorded, unreadable = mission_conditions(captures_dir)
    problems += [Problem(file, reason) for file, reason in unreadable]
    if recorded is not None:
        conditions = recorded.overridden_by(conditions)
    usable = captures.usable
    for capture in usable if plan is not None else ():
        if capture.sidecar.footprint is None:
            problems.append(Problem(capture.sidecar_path.name,
                                    "no footprint: the frame counts for no coverage"))
    coverage = measure_captures(plan, captures.captures) if plan is not None else None
    if coverage is not None:
        problems += coverage.problems
    report = MissionReport(out, captures, coverage, conditions, problems=problems)

    prints = footprint_features(captures.captures)
    gap_layer = gap_features(coverage) if coverage is not None else []
    routes = route_features(captures.by_drone())
    _write_text(out / "footprints.geojson", json.dumps(to_geojson(prints + gap_layer)))
    _write_text(out / "routes.geojson", json.dumps(to_geojson(routes)))
    kml_layers = {"accepted": [f for f in prints if f.style == "accepted"],
                  "rejected": [f for f in prints if f.style == "rejected"]}
    if gap_layer:
        kml_layers["gaps"] = gap_layer
    _write_text(out / "footprints.kml", to_kml("footprints", kml_layers))
    _write_text(out / "routes.kml", to_kml("routes", {"routes": routes}))
    accepted = captures.accepted
    lines, odm_problems = geo_lines(accepted)
    problems += odm_problems
    _write_text(out / "geo.txt", "\n".join(lines) + "\n")
    thermal = [c for c in accepted if c.sidecar.frame_kind == "thermal"]
    pvhawk_frames = 0
    if thermal:
        pvhawk_frames, pvhawk_problems = write_pvhawk(out / PVHAWK_FOLDER,
                                                      captures.by_drone(thermal))
        problems += pvhawk_problems

    summary = _counts(captures)
    summary["geo_txt_frames"] = len(lines) - 1
    summary["pvhawk_frames"] = pvhawk_frames
    if coverage is not None:
        summary.update(coverage.summary())
    summary["conditions"] = conditions.to_dict() if conditions is not None else None
    summary["warnings"] = (conditions or Conditions()).warnings(thermal=bool(thermal)
                                                                or "thermal" in summary["kinds"])
    summary["problems"] = [p.to_dict() for p in problems]
    if draw_map:
        summary["map"] = _draw_map(report, out / "map.png")
    report.summary = summary
    _write_text(out / "report.json", json.dumps(summary, indent=2, sort_keys=True))
    _write_text(out / "report.txt", _text(summary, conditions))
    return report


def _draw_map(report: MissionReport, path: Path) -> str | None:
    flown = {drone: [(c.sidecar.lat, c.sidecar.lon) for c in group]
             for drone, group in report.captures.by_drone().items()}
    layer = report.coverage_layer()
    if not any(flown.values()) and layer is None:
        return None
    shots = len(report.captures.captures)
    title = f"{len(flown)} drone(s), {shots} captures"
    if report.coverage is not None:
        title += f", coverage {report.coverage.coverage.fraction * 100:.2f}%"
    draw_routes(path, {}, {}, flown=flown, title=title, coverage=layer)
    return path.name
