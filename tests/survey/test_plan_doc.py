"""The plan file: what `pvswarm plan` writes reads back into the same passes and targets
(GEOS's own GeoJSON reader takes it too), and a malformed plan is refused with where and
why."""

from __future__ import annotations

import copy
import json
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
import shapely

from survey.accounting import gaps, measure
from survey.files import FileProblem, read_plan, write_plan
from survey.footprints import plan_footprints
from survey.plan_doc import (
    PLAN_MEMBER,
    PlanDocumentError,
    pass_feature,
    plan_from_document,
    plan_to_document,
)
from survey.plant import plant_from_geojson
from survey.synth import fixed_tilt_plant
from tests.survey.helpers import OVERLAY_NOISE_M2, plan_of

PLAN = plan_of(plant_from_geojson(fixed_tilt_plant()))
DOC = json.loads(json.dumps(plan_to_document(PLAN)))


def test_a_written_plan_reads_back_into_the_same_passes_and_targets(tmp_path: Path) -> None:
    path = tmp_path / "plan.geojson"
    write_plan(path, PLAN)
    back = read_plan(path)
    assert back.camera == PLAN.camera
    assert back.settings == replace(PLAN.settings, max_gap_m=5.0)
    assert (back.altitude_m, back.speed_m_s) == (32.5, 1.875)
    assert [p.id for p in back.passes] == [p.id for p in PLAN.passes]
    for a, b in zip(back.passes, PLAN.passes, strict=True):
        assert a.start == pytest.approx(b.start, abs=2e-3)
        assert a.end == pytest.approx(b.end, abs=2e-3)
        assert (a.captures, a.targets, a.heading_deg) == (b.captures, b.targets,
                                                          pytest.approx(b.heading_deg))
    assert [t.id for t in back.targets] == [t.id for t in PLAN.targets]
    covered = measure(back.targets, plan_footprints(back.camera, back.passes))
    assert covered.uncovered_m2 < OVERLAY_NOISE_M2
    assert gaps(back.passes, covered).passes == ()


def test_geos_reads_the_plan_as_geojson_with_every_pass_and_target(tmp_path: Path) -> None:
    path = tmp_path / "plan.geojson"
    write_plan(path, PLAN)
    collection = shapely.from_geojson(path.read_text())
    kinds = [g.geom_type for g in collection.geoms]
    assert kinds.count("LineString") == len(PLAN.passes)
    assert kinds.count("Polygon") == len(PLAN.targets)


def test_the_document_holds_the_settings_and_each_pass_its_flight() -> None:
    header = DOC[PLAN_MEMBER]
    assert header["version"] == 1
    assert header["camera"]["name"] == "thermal-640"
    assert (header["gsd_cm"], header["altitude_m"], header["alt_ref"]) == (3.0, 32.5, "home")
    assert header["footprint_m"] == [15.36, 19.2]
    first = DOC["features"][0]
    assert first["geometry"]["type"] == "LineString"
    assert len(first["geometry"]["coordinates"]) == 2
    assert all(len(c) == 2 for c in first["geometry"]["coordinates"])
    assert set(first["properties"]) == {
        "role", "id", "altitude_m", "alt_ref", "speed_m_s", "heading_deg", "capture_spacing_m",
        "captures", "length_m", "band_m", "reach_m", "targets"}
    assert DOC["features"][-1]["properties"] == {"role": "target",
                                                 "id": PLAN.targets[-1].id}


def test_a_refly_pass_is_written_as_a_pass_the_reader_takes() -> None:
    refly = PLAN.passes[0].stretch(2, 4, "B1-L1-P1~2")
    doc = copy.deepcopy(DOC)
    doc["features"].append(json.loads(json.dumps(pass_feature(PLAN.frame, refly))))
    back = plan_from_document(doc)
    assert back.passes[-1].id == "B1-L1-P1~2"
    assert back.passes[-1].captures == 3
    assert back.passes[-1].reach_m == pytest.approx((PLAN.capture_spacing_m / 2,) * 2, abs=1e-4)


def _first_pass(doc: dict[str, Any]) -> dict[str, Any]:
    feature: dict[str, Any] = doc["features"][0]
    return feature


Edit = Callable[[dict[str, Any]], None]
BROKEN: list[tuple[str, Edit, str]] = [
    ("no header", lambda d: d.pop(PLAN_MEMBER), "no 'pvswarm_plan' member"),
    ("newer", lambda d: d[PLAN_MEMBER].update(version=2), "version 2 is not the plan version"),
    ("gsd", lambda d: d[PLAN_MEMBER].update(gsd_cm=-3),
     "pvswarm_plan.gsd_cm: expected `float` > 0"),
    ("altitude", lambda d: d[PLAN_MEMBER].update(altitude_m=40.0),
     "altitude_m 40 does not give gsd_cm 3"),
    ("camera", lambda d: d[PLAN_MEMBER]["camera"].update(focal_mm="13"),
     "pvswarm_plan.camera.focal_mm"),
    ("origin", lambda d: d[PLAN_MEMBER].update(origin=[200, 0]), "pvswarm_plan.origin[0]"),
    ("role", lambda d: _first_pass(d)["properties"].pop("role"),
     "feature 0: properties.role None is not 'pass', 'target' or 'launch'"),
    ("speed", lambda d: _first_pass(d)["properties"].update(speed_m_s=0),
     "feature 0.speed_m_s: expected `float` > 0"),
    ("captures", lambda d: _first_pass(d)["properties"].update(captures=2.5),
     "feature 0.captures: expected `int`"),
    ("three positions", lambda d: _first_pass(d)["geometry"]["coordinates"].append([0, 0]),
     "feature 0 (B1-L1-P1): a pass is a LineString of exactly 2 positions"),
    ("length", lambda d: _first_pass(d)["properties"].update(length_m=99.0),
     "feature 0 (B1-L1-P1): length_m 99 disagrees"),
    ("heading", lambda d: _first_pass(d)["properties"].update(
        heading_deg=(_first_pass(d)["properties"]["heading_deg"] + 90) % 360),
     "is not the direction from start to end"),
    ("unknown target", lambda d: _first_pass(d)["properties"]["targets"].append("X9"),
     "pass B1-L1-P1: target 'X9' is not among the plan's targets"),
    ("twice", lambda d: d["features"].insert(1, copy.deepcopy(d["features"][0])),
     "pass id 'B1-L1-P1' appears twice"),
    ("ceiling", lambda d: _first_pass(d)["properties"].update(altitude_m=130.0),
     "altitude_m 130 is above the plan's ceiling"),
    ("band", lambda d: _first_pass(d)["properties"].update(band_m=[-12.0, 3.84]),
     "band_m [-12.0, 3.84] reaches beyond the footprint's half width (9.600 m"),
    ("spacing", lambda d: _first_pass(d)["properties"].update(capture_spacing_m=16.0,
                                                               captures=5, length_m=64.0),
     "leaves ground between frames"),
    ("too fast", lambda d: _first_pass(d)["properties"].update(speed_m_s=4.0),
     "speed_m_s 4 is above the blur limit (1.875 m/s at 32.5 m)"),
    ("target geometry", lambda d: d["features"][-1]["geometry"]["coordinates"][0].pop(),
     "outer ring is not closed"),
    ("no passes", lambda d: d.update(features=[f for f in d["features"]
                                               if f["properties"]["role"] == "target"]),
     "the plan has no passes"),
]


@pytest.mark.parametrize(("edit", "reason"), [(e, r) for _, e, r in BROKEN],
                         ids=[name for name, _, _ in BROKEN])
def test_a_malformed_plan_is_refused_with_where_and_why(edit: Edit, reason: str) -> None:
    doc = copy.deepcopy(DOC)
    edit(doc)
    with pytest.raises(PlanDocumentError) as err:
        plan_from_document(doc)
    assert reason in str(err.value)


def test_read_plan_names_the_file(tmp_path: Path) -> None:
    path = tmp_path / "plan.geojson"
    path.write_text('{"type": "FeatureCollection", "features": []}')
    with pytest.raises(FileProblem, match=r"plan\.geojson: no 'pvswarm_plan' member"):
        read_plan(path)
    path.write_text("[" * 50 + "]" * 50)
    with pytest.raises(FileProblem, match=r"plan\.geojson: nested deeper"):
        read_plan(path)
