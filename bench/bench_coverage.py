"""Coverage planning benchmarks, all printed in one run.

* planning time for the ~50 ha synthetic plant (read the file, plan, planned coverage),
  median of the repeats, against the goal of a few seconds (5 s) and against reading the
  plant alone measured in the same run;
* what coverage costs in the air, at 3 cm/px with the thermal preset: captures and flight
  time per hectare of plant for the coverage plan and for the point model (one frame per
  panel row at its centre, as the fleet flies today), each flown by one drone in a
  nearest-end order (passes at the planned speed, transits at cruise speed, a hover per
  point frame), with the share of the modules each one images;
* the accounting the agent will run: coverage of the 50 ha plan by all its frames, and the
  gaps after losing every twentieth frame.

`python -m bench bench_coverage`; `PVSWARM_BENCH_QUICK=1` runs fewer repeats.
"""

from __future__ import annotations

import math
import os
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import shapely

from survey.accounting import gaps, measure
from survey.camera import camera_preset
from survey.files import read_plant, write_json
from survey.footprints import plan_footprints, pose_footprint
from survey.passes import Pass
from survey.planner import CoveragePlan, PlanSettings, plan_coverage
from survey.plant import Plant
from survey.projection import Pose
from survey.summary import plan_summary
from survey.synth import fixed_tilt_plant, large_plant, tracker_plant

QUICK = bool(os.environ.get("PVSWARM_BENCH_QUICK"))
REPEATS = 1 if QUICK else 3
GOAL_S = 5.0
GSD_M = 0.03
CRUISE_M_S = 8.0
"""The agent's default cruise speed between work ([mission] cruise_speed_m_s)."""
HOVER_S = 1.0
"""The agent's default hover per point capture ([mission] capture_hover_s)."""
M2_PER_HA = 10_000.0
THERMAL = camera_preset("thermal-640")
SETTINGS = PlanSettings(gsd_m=GSD_M)
T = TypeVar("T")


def _timed(fn: Callable[[], T]) -> tuple[float, T]:
    times = []
    for _ in range(REPEATS):
        start = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), result


def _planning_time(path: Path) -> CoveragePlan:
    read_s, plant = _timed(lambda: read_plant(path))
    plan_s, plan = _timed(lambda: plan_coverage(plant, THERMAL, SETTINGS))
    cover_s, summary = _timed(lambda: plan_summary(plan))
    total = read_s + plan_s + cover_s
    print(f"planning the ~50 ha plant ({len(plant.targets)} tables, "
          f"{_plant_ha(plant):.1f} ha, median of {REPEATS}):")
    print(f"  read + validate {read_s:6.2f} s   plan {plan_s:6.2f} s   planned coverage "
          f"{cover_s:6.2f} s   total {total:6.2f} s")
    print(f"  total / goal ({GOAL_S:g} s) = {total / GOAL_S:.2f};  total / reading the plant "
          f"= {total / read_s:.1f}x")
    print(f"  {summary['passes']} passes, {summary['pass_length_m'] / 1000:.1f} km, "
          f"{summary['captures_planned']} captures, planned coverage "
          f"{summary['planned_coverage']}")
    return plan


def _plant_ha(plant: Plant) -> float:
    hull = shapely.union_all([t.enu for t in plant.targets]).convex_hull
    return float(hull.area) / M2_PER_HA


def _tour_s(segments: list[tuple[np.ndarray, np.ndarray, float]], start: np.ndarray) -> float:
    """One drone flying every (a, b, seconds) segment, entering each at its nearer end,
    transits at cruise speed, from `start` and back to it."""
    ends_a = np.array([s[0] for s in segments])
    ends_b = np.array([s[1] for s in segments])
    left = np.ones(len(segments), dtype=bool)
    here, total = start, 0.0
    for _ in range(len(segments)):
        da = np.where(left, np.hypot(*(ends_a - here).T), np.inf)
        db = np.where(left, np.hypot(*(ends_b - here).T), np.inf)
        i = int(np.argmin(np.minimum(da, db)))
        near_a = da[i] <= db[i]
        total += min(da[i], db[i]) / CRUISE_M_S + segments[i][2]
        here = ends_b[i] if near_a else ends_a[i]
        left[i] = False
    return total + float(np.hypot(*(here - start))) / CRUISE_M_S


def _corner(plant: Plant) -> np.ndarray:
    x0, y0, _, _ = shapely.total_bounds([t.enu for t in plant.targets])
    return np.array([x0, y0])


def _coverage_model(plan: CoveragePlan, plant: Plant) -> tuple[int, float]:
    segments = [(np.asarray(p.start), np.asarray(p.end), p.length_m / p.speed_m_s)
                for p in plan.passes]
    return sum(p.captures for p in plan.passes), _tour_s(segments, _corner(plant))


def _row_points(plant: Plant, rows: dict[str, str]) -> list[tuple[np.ndarray, float]]:
    """(centre, rows' compass heading) of every panel row: the point model's waypoints."""
    tables: dict[str, list[Any]] = {}
    for t in plant.targets:
        tables.setdefault(rows[t.id], []).append(t.enu)
    points = []
    for shapes in tables.values():
        hull = shapely.union_all(shapes).minimum_rotated_rectangle
        xy = np.asarray(hull.exterior.coords)[:3]
        edges = np.diff(xy, axis=0)
        long_edge = edges[int(np.argmax(np.hypot(*edges.T)))]
        heading = math.degrees(math.atan2(long_edge[0], long_edge[1])) % 180.0
        points.append((np.asarray(shapely.centroid(hull).coords[0]), heading))
    return points


def _point_model(plant: Plant, rows: dict[str, str], altitude_m: float) -> tuple[int, float,
                                                                                 float]:
    points = _row_points(plant, rows)
    seconds = _tour_s([(c, c, HOVER_S) for c, _ in points], _corner(plant))
    frames = [pose_footprint(THERMAL, Pose(float(c[0]), float(c[1]), altitude_m, h))
              for c, h in points]
    return len(points), seconds, measure(plant.targets, frames).fraction


def _per_hectare(name: str, doc: dict[str, Any], folder: Path) -> None:
    path = folder / f"{name}.geojson"
    write_json(path, doc)
    plant = read_plant(path)
    rows = {f["id"]: f["properties"]["row"] for f in doc["features"]}
    plan = plan_coverage(plant, THERMAL, SETTINGS)
    ha = _plant_ha(plant)
    captures, seconds = _coverage_model(plan, plant)
    covered = measure(plant.targets, plan_footprints(THERMAL, plan.passes)).fraction
    points, point_s, point_covered = _point_model(plant, rows, plan.altitude_m)
    print(f"  {name:10s} {ha:5.1f} ha  coverage plan: {captures / ha:6.0f} captures/ha, "
          f"{seconds / 60 / ha:5.1f} min/ha, modules imaged {covered:.4f}")
    print(f"  {'':10s} {'':8s} point model:   {points / ha:6.0f} captures/ha, "
          f"{point_s / 60 / ha:5.1f} min/ha, modules imaged {point_covered:.4f}")
    print(f"  {'':10s} {'':8s} ratio (coverage / point): captures {captures / points:5.1f}x, "
          f"flight time {seconds / point_s:5.1f}x")


def _accounting(plan: CoveragePlan) -> None:
    prints = plan_footprints(THERMAL, plan.passes)
    all_s, covered = _timed(lambda: measure(plan.targets, prints))
    kept = np.delete(prints, np.arange(0, len(prints), 20))
    lost_s, partial = _timed(lambda: measure(plan.targets, kept))
    gap_s, work = _timed(lambda: gaps(plan.passes, partial))
    stretches: tuple[Pass, ...] = work.passes
    print(f"accounting on the 50 ha plan ({len(prints)} frames, median of {REPEATS}):")
    print(f"  coverage of all frames {all_s:5.2f} s (fraction {covered.fraction:.6f});  "
          f"every 20th frame lost: coverage {lost_s:5.2f} s (fraction {partial.fraction:.6f}), "
          f"gaps {gap_s:5.2f} s")
    print(f"  {len(stretches)} re-fly stretches, {sum(p.captures for p in stretches)} captures "
          f"for {len(prints) - len(kept)} lost frames "
          f"({sum(p.length_m for p in stretches):.0f} m of "
          f"{sum(p.length_m for p in plan.passes):.0f} m planned)")


def main() -> None:
    one, five, fifteen = os.getloadavg()
    print(f"machine: {os.cpu_count()} cores, load average {one:.1f} / {five:.1f} / "
          f"{fifteen:.1f} (1/5/15 min; other work shares these cores)")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        write_json(folder / "large.geojson", large_plant())
        plan = _planning_time(folder / "large.geojson")
        print(f"\nper hectare at {GSD_M * 100:g} cm/px, {THERMAL.name}, one drone "
              f"(cruise {CRUISE_M_S:g} m/s, {HOVER_S:g} s hover per point frame):")
        for name, doc in (("fixed-tilt", fixed_tilt_plant()), ("tracker", tracker_plant()),
                          ("50 ha", large_plant())):
            _per_hectare(name, doc, folder)
        print()
        _accounting(plan)


if __name__ == "__main__":
    main()
