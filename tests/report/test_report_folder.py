"""The report folder built from capture folders: coverage recomputed from the sidecars'
footprints, the gaps where frames were rejected, footprints and routes as GeoJSON and KML
(validated against the OGC KML 2.2 schema), and bad files listed without stopping it."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
import shapely
from fastkml import kml
from fastkml.validator import validate

from ground.report import Conditions, MissionReport, write_report
from ground.report_map import GAP_COLOUR
from survey.accounting import measure
from survey.footprints import pass_footprints
from survey.planner import CoveragePlan
from survey.summary import plan_summary
from tests.report.helpers import MISSION, fly_plan, sidecar_doc
from tests.survey.helpers import plan_of, small_plant

AGREEMENT = 1e-3
"""The issue's bar: the recomputed coverage agrees with the summary to 0.1 %."""


@pytest.fixture(scope="module")
def plan() -> CoveragePlan:
    return plan_of(small_plant())


@pytest.fixture(scope="module")
def complete(plan: CoveragePlan, tmp_path_factory: pytest.TempPathFactory) -> MissionReport:
    root = tmp_path_factory.mktemp("complete")
    fly_plan(plan, root / "captures")
    return write_report(root / "captures", root / "report", plan=plan,
                        conditions=Conditions(820.0, 24.5, 2.0))


def _rejected_pass(plan: CoveragePlan) -> list[str]:
    first = plan.passes[0]
    return [f"d1-{first.id}-{k:03d}" for k in range(first.captures)]


@pytest.fixture(scope="module")
def gappy(plan: CoveragePlan, tmp_path_factory: pytest.TempPathFactory) -> MissionReport:
    """The first pass rejected whole, and a folder of bad files beside the good ones."""
    root = tmp_path_factory.mktemp("gappy")
    captures = root / "captures"
    fly_plan(plan, captures, rejected=_rejected_pass(plan))
    bad = captures / "d3" / MISSION
    bad.mkdir(parents=True)
    lon, lat = plan.frame.origin
    d = 0.00005
    near = {"lon": lon, "lat": lat, "footprint": [[lon - d, lat - d], [lon + d, lat - d],
                                                  [lon + d, lat + d], [lon - d, lat - d]]}
    (bad / "broken.json").write_text("{not json")
    (bad / "far-north.json").write_text(json.dumps(sidecar_doc(capture_id="x1", lat=95.0)))
    (bad / "lost-frame.json").write_text(json.dumps(sidecar_doc(
        capture_id="x2", drone_id="d3", file="lost-frame.tiff", **near)))
    blind = sidecar_doc(**{**near, "capture_id": "x3", "drone_id": "d3", "footprint": None,
                           "file": "blind.tiff"})
    (bad / "blind.json").write_text(json.dumps(blind))
    (bad / "blind.tiff").write_bytes((captures / "d2").rglob("*.tiff").__next__().read_bytes())
    return write_report(captures, root / "report", plan=plan, conditions=Conditions(450.0))


def test_every_accepted_frame_gives_the_planned_coverage(plan: CoveragePlan,
                                                         complete: MissionReport) -> None:
    s = complete.summary
    assert s["coverage_fraction"] == pytest.approx(plan_summary(plan)["planned_coverage"],
                                                   abs=1e-6)
    assert s["coverage_fraction"] >= 0.999999
    assert s["refly_segments"] == 0 and s["gaps"] == []
    assert s["gsd_cm_max"] == pytest.approx(3.0, rel=1e-3)
    assert s["problems"] == []


def test_the_recomputation_agrees_with_coverage_of_the_planned_footprints(
        plan: CoveragePlan, gappy: MissionReport) -> None:
    """What the sim would count (the ENU footprints of the accepted captures) and what the
    report recomputes from the sidecars' [lon, lat] rings agree to 0.1 %."""
    rejected = set(_rejected_pass(plan))
    prints = []
    for n, planned in enumerate(plan.passes):
        drone = f"d{n % 2 + 1}"
        prints += [fp for k, fp in enumerate(pass_footprints(plan.camera, planned))
                   if f"{drone}-{planned.id}-{k:03d}" not in rejected]
    direct = measure(plan.targets, prints)
    assert direct.fraction < 1.0
    assert gappy.summary["coverage_fraction"] == pytest.approx(direct.fraction, rel=AGREEMENT)
    assert gappy.summary["uncovered_m2"] == pytest.approx(direct.uncovered_m2, rel=AGREEMENT)


def test_a_rejected_pass_leaves_a_gap_to_refly_there(plan: CoveragePlan,
                                                     gappy: MissionReport) -> None:
    s = gappy.summary
    first = plan.passes[0]
    assert s["refly_segments"] >= 1
    assert all(g["id"].startswith(f"{first.id}~") for g in s["gaps"])
    rejected = shapely.union_all([shapely.Polygon(f["geometry"]["coordinates"][0])
                                  for f in _features(gappy.out / "footprints.geojson")
                                  if f["properties"]["style"] == "rejected"])
    for f in _features(gappy.out / "footprints.geojson"):
        if f["properties"]["style"] == "gap":
            gap = shapely.geometry.shape(f["geometry"])
            assert gap.difference(rejected).area < 1e-12  # the gap lies under rejected frames


def _features(path: Path) -> list[dict[str, Any]]:
    doc = json.loads(path.read_text())
    assert doc["type"] == "FeatureCollection"
    features: list[dict[str, Any]] = doc["features"]
    return features


def test_footprints_geojson_marks_each_frame_with_its_verdict(plan: CoveragePlan,
                                                              gappy: MissionReport) -> None:
    frames = [f for f in _features(gappy.out / "footprints.geojson")
              if f["properties"]["style"] in ("accepted", "rejected")]
    planned = sum(p.captures for p in plan.passes)
    assert len(frames) == planned + 1  # the bad files add one frame with a footprint
    rejected = [f for f in frames if f["properties"]["status"] == "rejected"]
    assert {f["id"] for f in rejected} == set(_rejected_pass(plan))
    assert all(f["properties"]["reasons"] == ["blur: 0.12 < 0.30"] for f in rejected)
    for f in frames:
        ring = f["geometry"]["coordinates"][0]
        assert f["geometry"]["type"] == "Polygon" and ring[0] == ring[-1]
        assert shapely.Polygon(ring).is_valid


def test_routes_follow_each_drone_through_its_captures(gappy: MissionReport) -> None:
    features = _features(gappy.out / "routes.geojson")
    lines = {f["properties"]["drone_id"]: f for f in features
             if f["geometry"]["type"] == "LineString"}
    assert set(lines) == {"d1", "d2", "d3"}
    points = [f for f in features if f["geometry"]["type"] == "Point"]
    assert len(points) == gappy.summary["captures"]
    blind = next(f for f in points if f["id"] == "x3")
    assert blind["properties"]["footprint_known"] is False


@pytest.mark.parametrize("name", ["footprints.kml", "routes.kml"])
def test_kml_validates_against_the_ogc_schema_and_parses(name: str,
                                                         gappy: MissionReport) -> None:
    path = gappy.out / name
    assert validate(file_to_validate=path)
    document = kml.KML.parse(path, strict=True)
    placemarks = [p for folder in document.features[0].features for p in folder.features]
    expected = len(_features(gappy.out / name.replace(".kml", ".geojson")))
    assert len(placemarks) == expected
    assert all(p.kml_geometry is not None for p in placemarks)


def test_bad_files_are_listed_with_their_reasons_and_the_report_goes_on(
        gappy: MissionReport) -> None:
    problems = {p["file"].split("/")[-1]: p["reason"] for p in gappy.summary["problems"]}
    assert "not valid JSON" in problems["broken.json"]
    assert "lat" in problems["far-north.json"]
    assert "lost-frame.tiff is missing" in problems["lost-frame.json"]
    assert "no footprint" in problems["blind.json"]
    s = gappy.summary
    assert s["frames_missing"] == 1 and s["frames_without_footprint"] == 1
    assert "x2" not in (gappy.out / "geo.txt").read_text()  # no frame, no line
    text = (gappy.out / "report.txt").read_text()
    assert "problem: d3/" in text and "broken.json" in text


def test_low_irradiance_is_warned_as_not_meeting_iec_62446_3(gappy: MissionReport,
                                                             complete: MissionReport) -> None:
    warning = "thermal results do not meet IEC TS 62446-3"
    assert any(warning in w for w in gappy.summary["warnings"])
    assert f"warning: irradiance 450 W/m² is below 600 W/m²: {warning}" in (
        gappy.out / "report.txt").read_text()
    assert complete.summary["warnings"] == []
    assert complete.summary["conditions"] == {"irradiance_w_m2": 820.0,
                                              "ambient_temp_c": 24.5, "wind_m_s": 2.0}
    assert "ambient temperature: 24.5 °C" in (complete.out / "report.txt").read_text()


def test_missing_conditions_on_a_thermal_mission_are_warned(plan: CoveragePlan,
                                                            tmp_path: Path) -> None:
    fly_plan(plan, tmp_path / "captures", drones=1)
    report = write_report(tmp_path / "captures", tmp_path / "report", plan=plan,
                          draw_map=False)
    assert report.summary["conditions"] is None
    assert any("irradiance not recorded" in w for w in report.summary["warnings"])
    assert not (tmp_path / "report" / "map.png").exists()


def _gap_pixels(path: Path) -> int:
    image = cv2.imread(str(path))[:, :, ::-1].astype(int)
    rgb = np.array([int(GAP_COLOUR[i:i + 2], 16) for i in (1, 3, 5)])
    return int((np.abs(image - rgb).sum(axis=2) < 30).sum())


def test_the_map_shows_gaps_only_where_there_are_some(complete: MissionReport,
                                                      gappy: MissionReport) -> None:
    assert gappy.summary["map"] == "map.png"
    assert _gap_pixels(gappy.out / "map.png") > 1000
    assert _gap_pixels(complete.out / "map.png") == 0


def test_without_a_plan_the_report_has_no_coverage_but_everything_else(
        plan: CoveragePlan, tmp_path: Path) -> None:
    fly_plan(plan, tmp_path / "captures", kind="rgb")
    report = write_report(tmp_path / "captures", tmp_path / "report")
    s = report.summary
    assert "coverage_fraction" not in s and s["pvhawk_frames"] == 0
    assert s["kinds"] == ["rgb"] and s["warnings"] == []
    assert s["geo_txt_frames"] == s["captures_accepted"] == sum(p.captures for p in plan.passes)
    assert (tmp_path / "report" / "map.png").stat().st_size > 0
