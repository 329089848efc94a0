"""Coverage accounting: planned footprints cover random plants completely; a missing frame
opens a gap only where it was, reported as that stretch of its pass alone, and re-flying
the stretch closes it; coverage only grows with more frames."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from survey.accounting import MIN_GAP_AREA_M2, gaps, measure
from survey.camera import CameraModel
from survey.footprints import (
    pass_footprints,
    plan_footprints,
    polygon_from_ring,
    pose_footprint,
    ring_lonlat,
)
from survey.limits import MAX_ID_CHARS
from survey.passes import refly_id
from survey.planner import CoveragePlan
from survey.plant import plant_from_geojson
from survey.projection import Pose
from survey.synth import BlockLayout, plant_document
from tests.survey.helpers import OVERLAY_NOISE_M2, THERMAL, plan_of, small_plant

PROPERTY = settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])

layouts = st.builds(
    BlockLayout, rows=st.integers(1, 4), tables=st.integers(1, 3),
    length_m=st.floats(4.0, 60.0), depth_m=st.floats(2.0, 4.5),
    pitch_m=st.floats(5.5, 11.0), gap_m=st.floats(0.5, 8.0))
plans = st.builds(
    lambda layout, axis, lat, overlap: plan_of(
        plant_from_geojson(plant_document(layout, axis_deg=axis, origin=(10.0, lat))),
        front_overlap=overlap, side_overlap=overlap),
    layouts, st.floats(-90.0, 90.0), st.floats(-60.0, 60.0), st.sampled_from([0.2, 0.5, 0.8]))


def _frames(plan: CoveragePlan) -> list[tuple[int, int, object]]:
    """(pass index, capture index, footprint) of every planned capture."""
    return [(i, k, fp) for i, p in enumerate(plan.passes)
            for k, fp in enumerate(pass_footprints(THERMAL, p))]


@PROPERTY
@given(plan=plans)
def test_planned_footprints_cover_random_plants_completely(plan: CoveragePlan) -> None:
    covered = measure(plan.targets, plan_footprints(THERMAL, plan.passes))
    assert covered.fraction == pytest.approx(1.0, abs=1e-9)
    assert gaps(plan.passes, covered).passes == ()


@PROPERTY
@given(plan=plans, data=st.data())
def test_a_missing_frame_opens_a_gap_only_where_it_was_and_its_refly_closes_it(
        plan: CoveragePlan, data: st.DataObject) -> None:
    frames = _frames(plan)
    gone = data.draw(st.integers(0, len(frames) - 1))
    pass_index, capture, footprint = frames[gone]
    kept = [fp for n, (_, _, fp) in enumerate(frames) if n != gone]
    covered = measure(plan.targets, kept)
    for hole in covered.uncovered.values():
        assert shapely.difference(hole, footprint).area < OVERLAY_NOISE_M2
    work = gaps(plan.passes, covered)
    assert work.unattributed_m2 == 0.0
    if covered.uncovered_m2 <= MIN_GAP_AREA_M2:
        assert work.passes == ()
        return
    parent = plan.passes[pass_index]
    assert [p.id for p in work.passes] == [f"{parent.id}~{capture}"]
    refly = work.passes[0]
    assert refly.captures == 1
    assert refly.capture_points()[0] == pytest.approx(parent.capture_points()[capture])
    again = measure(plan.targets, kept + list(pass_footprints(THERMAL, refly)))
    assert again.uncovered_m2 < MIN_GAP_AREA_M2
    assert gaps(plan.passes, again).passes == ()


@PROPERTY
@given(plan=plans, data=st.data())
def test_refly_stretches_hold_only_missing_captures_and_close_every_gap(
        plan: CoveragePlan, data: st.DataObject) -> None:
    frames = _frames(plan)
    missing = data.draw(st.sets(st.integers(0, len(frames) - 1), max_size=len(frames)))
    kept = [fp for n, (_, _, fp) in enumerate(frames) if n not in missing]
    work = gaps(plan.passes, measure(plan.targets, kept))
    missing_captures = {(plan.passes[i].id, k) for n, (i, k, _) in enumerate(frames)
                        if n in missing}
    refly_footprints = []
    for p in work.passes:
        parent_id, first = p.id.rsplit("~", 1)
        for k in range(int(first), int(first) + p.captures):
            assert (parent_id, k) in missing_captures
        refly_footprints += list(pass_footprints(THERMAL, p))
    after = measure(plan.targets, kept + refly_footprints)
    assert after.uncovered_m2 < MIN_GAP_AREA_M2
    assert gaps(plan.passes, after).passes == ()


@PROPERTY
@given(plan=plans, data=st.data())
def test_coverage_only_grows_with_more_frames(plan: CoveragePlan, data: st.DataObject) -> None:
    frames = [fp for _, _, fp in _frames(plan)]
    some = data.draw(st.sets(st.integers(0, len(frames) - 1)))
    more = some | data.draw(st.sets(st.integers(0, len(frames) - 1)))
    fewer = measure(plan.targets, [frames[i] for i in sorted(some)])
    bigger = measure(plan.targets, [frames[i] for i in sorted(more)])
    assert bigger.uncovered_m2 <= fewer.uncovered_m2 + OVERLAY_NOISE_M2


def test_a_frame_missing_over_a_table_with_little_overlap_leaves_a_gap_of_that_stretch() -> None:
    plan = plan_of(small_plant(), front_overlap=0.2, side_overlap=0.2)
    frames = _frames(plan)
    table = plan.targets[0].enu
    gone = next(n for n, (_, _, fp) in enumerate(frames)
                if table.contains(shapely.centroid(fp)))
    covered = measure(plan.targets, [fp for n, (_, _, fp) in enumerate(frames) if n != gone])
    assert covered.uncovered_m2 > 1.0
    assert covered.fraction < 1.0
    pass_index, capture, _ = frames[gone]
    work = gaps(plan.passes, covered)
    assert [p.id for p in work.passes] == [f"{plan.passes[pass_index].id}~{capture}"]


def test_a_lost_run_of_frames_is_one_stretch_not_the_whole_pass() -> None:
    plan = plan_of(small_plant(BlockLayout(rows=1, tables=3, length_m=30.0, depth_m=4.0,
                                           pitch_m=9.0)), front_overlap=0.2)
    longest = max(plan.passes, key=lambda p: p.captures)
    assert longest.captures >= 6
    others = [fp for p in plan.passes if p is not longest for fp in pass_footprints(THERMAL, p)]
    mine = list(pass_footprints(THERMAL, longest))
    covered = measure(plan.targets, others + mine[:2] + mine[5:])
    (refly,) = gaps(plan.passes, covered).passes
    assert refly.id == f"{longest.id}~2"
    assert refly.captures == 3
    assert refly.capture_points() == pytest.approx(longest.capture_points()[2:5])
    assert refly.length_m == pytest.approx(2 * longest.capture_spacing_m)


def test_uncovered_ground_outside_every_pass_is_reported_not_lost() -> None:
    plan = plan_of(small_plant())
    covered = measure(plan.targets, [])
    work = gaps(plan.passes[:1], covered)
    assert work.unattributed_m2 > 0.0
    assert work.unattributed_m2 < covered.uncovered_m2


def test_frames_coarser_than_asked_do_not_count_and_the_worst_gsd_is_reported() -> None:
    plan = plan_of(small_plant())
    prints = plan_footprints(THERMAL, plan.passes)
    gsd = np.full(len(prints), 0.03)
    gsd[0] = 0.031
    covered = measure(plan.targets, prints, gsd_m=gsd)
    assert covered.gsd_m_max == pytest.approx(0.031)
    gsd[:] = 0.05
    strict = measure(plan.targets, prints, gsd_m=gsd, max_gsd_m=0.0315)
    assert strict.frames_too_coarse == len(prints)
    assert strict.fraction == 0.0
    assert strict.gsd_m_max is None


def test_refly_ids_stay_within_the_fleets_limit() -> None:
    assert refly_id("B1-L3-P2", 7) == "B1-L3-P2~7"
    ident = "B1-L3-P2"
    for k in range(40):
        ident = refly_id(ident, 100 + k)
        assert len(ident) <= MAX_ID_CHARS
    assert ident.startswith("B1-L3-P2~")
    assert refly_id("x" * 64, 3) != refly_id("x" * 64, 4)


def test_a_sidecar_footprint_ring_reads_back_to_the_same_ground() -> None:
    plan = plan_of(small_plant())
    footprint = pose_footprint(THERMAL, Pose(3.0, -2.0, 32.5, heading_deg=40.0,
                                             pitch_deg=-80.0))
    ring = ring_lonlat(plan.frame, footprint)
    assert ring[0] == ring[-1]
    assert polygon_from_ring(plan.frame, ring).hausdorff_distance(footprint) < 0.002
    with pytest.raises(ValueError, match="not \\[lon, lat\\]"):
        polygon_from_ring(plan.frame, [[0, 0], [1, math.nan], [1, 1]])


def test_a_tilted_frame_sees_more_ground_than_a_nadir_one() -> None:
    camera = CameraModel("ir", "thermal", 640, 512, 12.0, 13.0, 8.0)
    nadir = pose_footprint(camera, Pose(0.0, 0.0, 32.5))
    tilted = pose_footprint(camera, Pose(0.0, 0.0, 32.5, pitch_deg=-70.0))
    assert nadir.area == pytest.approx(15.36 * 19.2)
    assert tilted.area > nadir.area
