"""`pvswarm sim --plan` on coverage plans end to end: stub autopilots and agents as real
processes on loopback, each drone's sim camera drawing the plan's tables (thermal-640 at
3 cm/px). Small plants (a fixed-tilt block and a tracker block) at a high speed-up keep the
suite's budget; the full-size example plants are measured by `bench/bench_coverage_flight.py`.
The fixed-tilt block and the autopilots started separately shoot through the vehicles'
MAVLink cameras (`--mavlink-camera`): every frame's pose is its CAMERA_IMAGE_CAPTURED.
Every run's passes are flown at their heading, measured in the flown tracks.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pymap3d
import pytest

from fleetsim.runner import launch_point
from ground.mission_plan import coverage_work
from survey.accounting import measure
from survey.camera import PRESETS
from survey.files import write_plan
from survey.footprints import polygon_from_ring
from survey.planner import CoveragePlan
from tests import support
from tests.agent.plans import small_plan
from tests.exiftool import read_tags
from tests.support import REPO_ROOT, ProcessGroup, free_port_block

pytestmark = pytest.mark.slow

THERMAL = PRESETS["thermal-640"]
ASKED_GSD_CM = 3.0
SIM_TIMEOUT_S = 300
MAX_HEADING_ERROR_DEG = 5.0


def fixed_tilt() -> CoveragePlan:
    """Fixed-tilt tables (25 m x 4 m, 9.5 m pitch) in six rows of two, rows turned 7 deg."""
    return small_plan(rows=6, tables=2, length_m=25.0, camera=THERMAL, axis_deg=7.0)


def trackers() -> CoveragePlan:
    """Single-axis trackers (60 m x 2.4 m, 6.5 m pitch), north-south."""
    from survey.planner import PlanSettings, plan_coverage
    from survey.plant import plant_from_geojson
    from survey.synth import BlockLayout, plant_document
    from tests.agent.plans import ORIGIN

    layout = BlockLayout(rows=8, tables=1, length_m=60.0, depth_m=2.4, pitch_m=6.5)
    plant = plant_from_geojson(plant_document(layout, axis_deg=90.0, origin=ORIGIN))
    return plan_coverage(plant, THERMAL, PlanSettings(gsd_m=ASKED_GSD_CM / 100))


def run_sim(procs: ProcessGroup, out: Path, *args: str) -> dict[str, Any]:
    return support.run_sim(procs, out, *args, timeout=SIM_TIMEOUT_S)


def sidecars(summary: dict[str, Any]) -> list[tuple[Path, dict[str, Any]]]:
    paths = [p for p in Path(summary["captures"]).rglob("*.json") if not p.name.startswith(".")]
    return [(p, json.loads(p.read_text())) for p in sorted(paths)]


def coverage_from_sidecars(plan: CoveragePlan, summary: dict[str, Any]) -> float:
    """Coverage recomputed from the accepted frames' footprints alone."""
    prints = [polygon_from_ring(plan.frame, doc["footprint"]) for _, doc in sidecars(summary)
              if doc["ok"] and doc["footprint"]]
    return measure(plan.targets, prints).fraction


def check_frames_geotags(summary: dict[str, Any]) -> None:
    """exiftool reads GPS and the drone-dji attitude of every accepted frame, as recorded."""
    accepted = [(p, doc) for p, doc in sidecars(summary) if doc["ok"]]
    tags = read_tags([p.with_name(doc["file"]) for p, doc in accepted])
    for _, doc in accepted:
        t = tags[doc["file"]]
        e, n, _ = pymap3d.geodetic2enu(t["Composite:GPSLatitude"], t["Composite:GPSLongitude"],
                                       0.0, doc["lat"], doc["lon"], 0.0)
        assert (e * e + n * n) ** 0.5 < 1.0, doc["file"]
        # DJI's "+90.00": a string to exiftool, a number once signed negative
        pitch = float(t["XMP-drone-dji:GimbalPitchDegree"])
        assert pitch == pytest.approx(doc["gimbal_pitch_deg"], abs=0.01)
        for tag, key in (("GimbalYawDegree", "gimbal_yaw_deg"),
                         ("FlightYawDegree", "flight_yaw_deg")):
            yaw = float(t[f"XMP-drone-dji:{tag}"])
            assert (yaw - doc[key] + 180) % 360 - 180 == pytest.approx(0.0, abs=0.01)


def check_mavlink_camera_poses(summary: dict[str, Any]) -> None:
    """Every frame's pose is its camera's report, the gimbal as it reported itself: held at
    the configured nadir."""
    docs = [doc for _, doc in sidecars(summary)]
    assert docs and all(doc["pose_source"] == "camera" for doc in docs)
    assert all(abs(doc["gimbal_pitch_deg"] + 90.0) <= 1.0 for doc in docs)


def check_pass_headings(summary: dict[str, Any], plan: CoveragePlan) -> None:
    """Each pass flown at its row-aligned heading: every track sample along it within 5 deg."""
    errors = summary["pass_heading_error_deg"]
    assert set(errors) == {p.id for p in plan.passes}
    assert summary["pass_heading_samples"] >= 2 * len(plan.passes)
    assert summary["pass_heading_error_deg_max"] <= MAX_HEADING_ERROR_DEG, errors


@pytest.mark.parametrize(("make_plan", "camera"), [(fixed_tilt, ["--mavlink-camera"]),
                                                   (trackers, [])],
                         ids=["fixed-tilt-mavlink-camera", "trackers"])
def test_a_plant_is_covered_despite_a_lost_drone_and_a_blurred_camera(
    procs: ProcessGroup, tmp_path: Path, make_plan: Any, camera: list[str],
) -> None:
    plan = make_plan()
    path = tmp_path / "plan.geojson"
    write_plan(path, plan)
    summary = run_sim(procs, tmp_path / "out", "--drones", "4", "--plan", str(path),
                      "--kill", "2@0.4", "--blur", "3@0.3", "--speedup", "10", *camera)
    assert summary["outcome"] == "complete"
    assert summary["faults_not_applied"] == [] and summary["faults_skipped"] == []
    assert summary["coverage_fraction"] >= 0.999
    assert summary["gsd_cm_max"] <= ASKED_GSD_CM * 1.05
    assert summary["passes_total"] == summary["waypoints_total"] == len(plan.passes)
    assert summary["waypoints_inspected"] == len(plan.passes)
    assert summary["refly_segments"] == 0
    assert summary["captures_rejected"] >= 1  # the blurred frames
    assert summary["refly_flown"] >= 1  # their gap, and the lost drone's work, flown again
    assert summary["per_drone"]["2"]["state"] == "killed"
    assert summary["per_drone"]["3"]["state"].startswith("retired: bad camera")
    assert summary["knowledge_bases_equal"]
    assert abs(coverage_from_sidecars(plan, summary) - summary["coverage_fraction"]) <= 0.001
    check_frames_geotags(summary)
    check_pass_headings(summary, plan)
    if camera:
        check_mavlink_camera_poses(summary)
    assert Path(summary["map"]).stat().st_size > 10_000


def test_the_same_sim_flies_autopilots_started_as_px4_sitl_would_be(
    procs: ProcessGroup, tmp_path: Path,
) -> None:
    plan = small_plan(rows=3, tables=1, length_m=30.0, camera=THERMAL)
    path = tmp_path / "plan.geojson"
    write_plan(path, plan)
    lat, lon = launch_point(coverage_work(plan).targets)
    base = free_port_block(2)
    speedup = "10"
    vehicles = procs.start([
        sys.executable, "-m", "pvswarm", "stub-autopilot", "--count", "2",
        "--mavlink-port", str(base), "--local-port", "0", "--speedup", speedup,
        "--home", f"{lat},{lon},50", "--home", f"{lat},{lon},50",
        "--params", str(REPO_ROOT / "deploy" / "examples" / "px4-failsafe.params"),
    ], stderr=subprocess.DEVNULL)  # as a crew loads the recommended failsafes into SITL
    assert vehicles.stdout is not None and vehicles.stdout.readline()  # its ready line
    summary = run_sim(procs, tmp_path / "out", "--drones", "2", "--plan", str(path),
                      "--speedup", speedup, "--autopilot", f"udpin://127.0.0.1:{base}",
                      "--autopilot", f"udpin://127.0.0.1:{base + 1}", "--mavlink-camera")
    assert summary["outcome"] == "complete"
    assert summary["coverage_fraction"] >= 0.999
    assert summary["waypoints_inspected"] == len(plan.passes)
    check_mavlink_camera_poses(summary)
    check_pass_headings(summary, plan)
    check_frames_geotags(summary)
