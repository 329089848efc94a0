"""The planner: altitude from the GSD, lines along the rows spaced by the side overlap,
passes cut at roads, captures spaced by the front overlap, speed within the blur budget,
every table inside a footprint with margin, and plans the camera cannot meet refused."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from survey.accounting import GRID_M, measure
from survey.camera import CameraModel, camera_preset
from survey.footprints import pass_footprints, plan_footprints
from survey.passes import compass_heading
from survey.plan_doc import plan_to_document
from survey.planner import EDGE_MARGIN, PlanRefused, PlanSettings, plan_coverage
from survey.plant import plant_from_geojson
from survey.synth import BlockLayout, fixed_tilt_plant, plant_document, tracker_plant
from tests.survey.helpers import OVERLAY_NOISE_M2, THERMAL, plan_of, small_plant

RGB = camera_preset("rgb-20mp")


def _along_across(p_start: np.ndarray, heading_deg: float, points: np.ndarray) -> np.ndarray:
    h = math.radians(heading_deg)
    along = np.array([math.sin(h), math.cos(h)])
    left = np.array([-along[1], along[0]])
    rel = points - p_start
    return np.column_stack([rel @ along, rel @ left])


def test_altitude_is_the_pinhole_altitude_for_the_gsd() -> None:
    plan = plan_of(plant_from_geojson(fixed_tilt_plant()))
    assert plan.altitude_m == pytest.approx(0.03 * 13e-3 / 12e-6)
    assert plan.footprint_m == pytest.approx((15.36, 19.2))
    rgb = plan_coverage(small_plant(), RGB, PlanSettings(gsd_m=0.01))
    assert rgb.altitude_m == pytest.approx(0.01 * 8.8e-3 / 2.4e-6)


@pytest.mark.parametrize("make", [fixed_tilt_plant, tracker_plant])
def test_generated_plants_are_fully_covered_along_their_rows(make: object) -> None:
    plant = plant_from_geojson(make())  # type: ignore[operator]
    plan = plan_of(plant)
    assert measure(plant.targets, plan_footprints(THERMAL, plan.passes)).fraction == \
        pytest.approx(1.0, abs=1e-9)
    assert plan.speed_m_s <= THERMAL.max_speed_m_s(plan.altitude_m)
    axis = 7.0 if make is fixed_tilt_plant else 90.0
    for p in plan.passes:
        assert abs((p.heading_deg - compass_heading(axis) + 90) % 180 - 90) < 0.1


def test_lines_are_spaced_by_the_side_overlap_and_captures_by_the_front_overlap() -> None:
    plan = plan_of(plant_from_geojson(tracker_plant()), front_overlap=0.7, side_overlap=0.5)
    along, across = plan.footprint_m
    assert plan.capture_spacing_m == pytest.approx(along * 0.3)
    assert plan.line_spacing_m == pytest.approx(across * 0.5)
    first_block = [p for p in plan.passes if p.id.startswith("B1-") and p.id.endswith("-P1")]
    offsets = _along_across(np.asarray(first_block[0].start), first_block[0].heading_deg,
                            np.array([p.start for p in first_block]))[:, 1]
    assert np.diff(np.sort(offsets)) == pytest.approx(plan.line_spacing_m, abs=1e-6)
    for p in plan.passes:
        steps = np.diff(p.capture_points(), axis=0)
        assert np.hypot(*steps.T) == pytest.approx(plan.capture_spacing_m)


def _road_plant(road_m: float) -> tuple[BlockLayout, object]:
    layout = BlockLayout(rows=4, tables=4, length_m=25.0, depth_m=4.0, pitch_m=9.5, gap_m=1.0,
                         split_after=2, road_m=road_m)
    return layout, plant_from_geojson(plant_document(layout))


def test_a_road_across_the_rows_cuts_every_line_and_no_pass_flies_over_it() -> None:
    _, plant = _road_plant(road_m=7.0)
    plan = plan_of(plant)
    by_id = {t.id: t.enu for t in plant.targets}  # type: ignore[attr-defined]
    road_mid = (by_id["B1-R1-T2"].bounds[2] + by_id["B1-R1-T3"].bounds[0]) / 2
    lines = {p.id.rsplit("-", 1)[0] for p in plan.passes}
    assert len(plan.passes) == 2 * len(lines)
    for p in plan.passes:
        east = sorted((p.start[0], p.end[0]))
        assert not east[0] < road_mid < east[1], p.id


def test_gaps_shorter_than_max_gap_are_flown_over() -> None:
    _, plant = _road_plant(road_m=3.0)
    plan = plan_of(plant)
    lines = {p.id.rsplit("-", 1)[0] for p in plan.passes}
    assert len(plan.passes) == len(lines)
    bridged = plan_of(_road_plant(road_m=7.0)[1], max_gap_m=8.0)  # type: ignore[arg-type]
    assert len(bridged.passes) == len({p.id.rsplit("-", 1)[0] for p in bridged.passes})


def test_every_table_lies_inside_a_footprint_with_the_margin() -> None:
    plant = plant_from_geojson(fixed_tilt_plant())
    plan = plan_of(plant)
    along, across = plan.footprint_m
    cells = np.concatenate([p.cells() for p in plan.passes])
    union = shapely.union_all(cells, grid_size=GRID_M)
    for target in plant.targets:
        assert shapely.difference(target.enu, union).area < OVERLAY_NOISE_M2, target.id
    for p in plan.passes:
        for centre, cell in zip(p.capture_points(), p.cells(), strict=True):
            local = _along_across(centre, p.heading_deg, np.asarray(cell.exterior.coords))
            assert np.abs(local[:, 0]).max() <= along * (0.5 - EDGE_MARGIN) + 1e-6
            assert np.abs(local[:, 1]).max() <= across * (0.5 - EDGE_MARGIN) + 1e-6
        corners = _along_across(np.asarray(p.start), p.heading_deg,
                                np.asarray(pass_footprints(THERMAL, p)[0].exterior.coords))
        assert np.abs(corners[:, 1]).max() == pytest.approx(across / 2)


def test_the_speed_is_the_least_of_blur_max_speed_and_capture_rate() -> None:
    plant = small_plant()
    assert (plan_of(plant).speed_m_s, plan_of(plant).speed_limited_by) == (1.875, "blur")
    capped = plan_of(plant, max_speed_m_s=1.2)
    assert (capped.speed_m_s, capped.speed_limited_by) == (1.2, "max-speed")
    assert all(p.speed_m_s == 1.2 for p in capped.passes)
    rgb = plan_coverage(plant, RGB, PlanSettings(gsd_m=0.01, front_overlap=0.95))
    assert rgb.speed_limited_by == "capture-rate"
    assert rgb.speed_m_s == pytest.approx(rgb.capture_spacing_m / 1.0)
    assert rgb.speed_m_s < RGB.max_speed_m_s(rgb.altitude_m)


@pytest.mark.parametrize(("camera", "settings", "reason"), [
    (THERMAL, PlanSettings(gsd_m=0.03, ceiling_m=30.0),
     "needs 32.5 m, above the 30 m ceiling"),
    (RGB, PlanSettings(gsd_m=0.002), "needs 7.3 m, below the lowest safe altitude of 10 m"),
    (THERMAL, PlanSettings(gsd_m=0.03, side_overlap=0.1), "side overlap 0.1 is outside"),
    (THERMAL, PlanSettings(gsd_m=0.03, front_overlap=0.99), "front overlap 0.99 is outside"),
    (THERMAL, PlanSettings(gsd_m=math.nan), "GSD (cm/px) nan is outside"),
    (THERMAL, PlanSettings(gsd_m=0.03, max_speed_m_s=0.1), "max speed (m/s) 0.1 is outside"),
    (CameraModel("slow", "thermal", 640, 512, 12.0, 13.0, 60.0), PlanSettings(gsd_m=0.03),
     "the blur limit allows only 0.25 m/s"),
])
def test_a_plan_the_camera_cannot_meet_is_refused_with_the_reason(
        camera: CameraModel, settings: PlanSettings, reason: str) -> None:
    with pytest.raises(PlanRefused) as err:
        plan_coverage(small_plant(), camera, settings)
    assert reason in str(err.value)


def test_blocks_of_different_orientation_get_lines_along_their_own_rows() -> None:
    layout = BlockLayout(rows=3, tables=2, length_m=25.0, depth_m=4.0, pitch_m=9.0)
    a = plant_document(layout, axis_deg=0.0)
    b = plant_document(layout, axis_deg=30.0, origin=(-5.9876 + 0.002, 37.4419))
    for f in b["features"]:
        f["id"] = f["properties"]["id"] = "east-" + f["id"]
    plant = plant_from_geojson({"type": "FeatureCollection",
                                "features": a["features"] + b["features"]})
    plan = plan_of(plant)
    headings = {round(p.heading_deg, 1) for p in plan.passes}
    assert headings == {90.0, 60.0}
    assert measure(plant.targets, plan_footprints(THERMAL, plan.passes)).fraction == \
        pytest.approx(1.0, abs=1e-9)


def test_an_asked_heading_lays_every_line_across_the_rows_and_still_covers() -> None:
    plant = plant_from_geojson(fixed_tilt_plant())
    plan = plan_of(plant, line_heading_deg=353.0)
    assert {round(p.heading_deg, 1) for p in plan.passes} == {173.0}
    assert measure(plant.targets, plan_footprints(THERMAL, plan.passes)).fraction == \
        pytest.approx(1.0, abs=1e-9)
    along = plan_of(plant)
    assert sum(p.length_m for p in plan.passes) > sum(p.length_m for p in along.passes)


def test_arrays_drawn_as_one_polygon_each_are_covered() -> None:
    layout = BlockLayout(rows=2, tables=2, length_m=40.0, depth_m=38.0, pitch_m=45.0,
                         gap_m=6.0)
    plant = plant_from_geojson(plant_document(layout, axis_deg=20.0))
    plan = plan_of(plant)
    assert measure(plant.targets, plan_footprints(THERMAL, plan.passes)).fraction == \
        pytest.approx(1.0, abs=1e-9)


def test_the_same_plant_and_settings_give_the_same_plan() -> None:
    first = plan_to_document(plan_of(plant_from_geojson(fixed_tilt_plant())))
    again = plan_to_document(plan_of(plant_from_geojson(fixed_tilt_plant())))
    assert first == again


layouts = st.builds(
    BlockLayout,
    rows=st.integers(1, 5), tables=st.integers(1, 3),
    length_m=st.floats(3.0, 90.0), depth_m=st.floats(2.0, 5.0),
    pitch_m=st.floats(5.5, 12.0), gap_m=st.floats(0.3, 9.0),
)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(layout=layouts, axis=st.floats(-90.0, 90.0), lat=st.floats(-65.0, 65.0),
       lon=st.floats(-179.0, 179.0), side=st.sampled_from([0.2, 0.6, 0.8]))
def test_any_plant_at_any_orientation_and_latitude_is_fully_covered_along_its_rows(
        layout: BlockLayout, axis: float, lat: float, lon: float, side: float) -> None:
    plant = plant_from_geojson(plant_document(layout, axis_deg=axis, origin=(lon, lat)))
    plan = plan_of(plant, side_overlap=side)
    covered = measure(plant.targets, plan_footprints(THERMAL, plan.passes))
    assert covered.uncovered_m2 < OVERLAY_NOISE_M2
    if layout.length_m >= 2 * layout.depth_m:
        for p in plan.passes:
            assert abs((p.heading_deg - compass_heading(axis) + 90) % 180 - 90) < 0.5
