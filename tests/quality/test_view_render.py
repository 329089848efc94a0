"""The view renderer: tables where the homography puts them, the same ground in every frame,
radiometric thermal counts, real anomalies, and clear errors for bad input.

Homographies come from `survey.projection.ground_to_image`, as the simulation's do.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from numpy.typing import NDArray

from quality.synth import Defects, ViewScene, render_view
from quality.synth.tables import ModuleSpec, table_from_polygon
from survey.camera import PRESETS, CameraModel
from survey.projection import Pose, ground_to_image

THERMAL = PRESETS["thermal-640"]
RGB_640 = CameraModel("rgb-640", "rgb", 640, 512, 12.0, 13.0, 1.0)  # thermal's optics
SIZE = (640, 512)
ALTITUDE_M = 32.5  # 3 cm/px with these optics
CLEAN = Defects(noise=0.0)
# no module gaps and no shadows: a table is warm from edge to edge, the ground is not
PLAIN = ViewScene(ground="soil", module_delta_k=15.0, shadow_depth=0.0,
                  module=ModuleSpec(gap_m=0.0))


def rectangle(east: float, north: float, length: float, depth: float,
              heading_deg: float) -> NDArray[np.float64]:
    """A table `length` m along `heading_deg` (clockwise from north), centred on (east,
    north)."""
    a = np.radians(heading_deg)
    along, across = np.array([np.sin(a), np.cos(a)]), np.array([np.cos(a), -np.sin(a)])
    c = np.array([east, north])
    hl, hd = along * length / 2, across * depth / 2
    return np.array([c - hl - hd, c + hl - hd, c + hl + hd, c - hl + hd])


def table_mask(homography: NDArray[np.float64], polygon: NDArray[np.float64],
               grow_px: int) -> NDArray[np.bool_]:
    """Pixels whose centres lie inside the projected polygon, grown (or shrunk, when
    negative) by `grow_px`."""
    points = np.column_stack([polygon, np.ones(len(polygon))]) @ homography.T
    pixels = points[:, :2] / points[:, 2:3] - 0.5  # corner-origin to pixel centres
    mask = np.zeros((SIZE[1], SIZE[0]), np.uint8)
    cv2.fillPoly(mask, [np.rint(pixels * 16).astype(np.int32)], 1, shift=4)
    kernel = np.ones((2 * abs(grow_px) + 1,) * 2, np.uint8)
    mask = cv2.dilate(mask, kernel) if grow_px > 0 else cv2.erode(mask, kernel)
    return mask.astype(bool)


@pytest.mark.parametrize(("east", "north", "heading", "pose"), [
    (0.0, 0.0, 0.0, Pose(0.0, 0.0, ALTITUDE_M)),
    (2.0, -1.0, 37.0, Pose(1.0, 0.5, ALTITUDE_M, heading_deg=20.0)),
    (-3.0, 2.0, 90.0, Pose(0.0, 0.0, 40.0, heading_deg=200.0, pitch_deg=-82.0, roll_deg=2.0)),
])
def test_table_pixels_lie_where_the_homography_puts_them(east: float, north: float,
                                                         heading: float, pose: Pose) -> None:
    table = rectangle(east, north, 12.0, 4.02, heading)
    homography = ground_to_image(THERMAL, pose)
    counts = render_view(homography, SIZE, [table], "thermal", CLEAN, scene=PLAIN)
    warm = counts > PLAIN.offset_counts + PLAIN.counts_per_k * (PLAIN.ground_temp_c + 7.5)
    inside, outside = table_mask(homography, table, -2), ~table_mask(homography, table, 2)
    assert inside.sum() > 1000
    assert warm[inside].mean() > 0.99
    assert warm[outside].mean() < 0.001


def test_rgb_tables_are_blue_cells_and_the_ground_is_not() -> None:
    table = rectangle(0.0, 0.0, 15.0, 4.02, 90.0)
    homography = ground_to_image(RGB_640, Pose(0.0, 0.0, ALTITUDE_M))
    frame = render_view(homography, SIZE, [table], "rgb", CLEAN, scene=PLAIN).astype(int)
    blue = frame[:, :, 2] > frame[:, :, 0] + 20
    assert blue[table_mask(homography, table, -3)].mean() > 0.6  # cells; frames are grey
    assert blue[~table_mask(homography, table, 2)].mean() < 0.001


def _left_edge_px(counts: NDArray[np.uint16], level: float) -> float:
    """Sub-pixel column where the mean row profile first rises through `level`."""
    profile = counts.astype(np.float64).mean(axis=0)
    i = int(np.argmax(profile > level))
    return i - 1 + (level - profile[i - 1]) / (profile[i] - profile[i - 1])


def test_a_frame_shot_5_m_off_track_shows_the_tables_5_m_off() -> None:
    tracker = rectangle(0.0, 0.0, 80.0, 2.4, 0.0)  # north-south: a column of the image
    level = PLAIN.offset_counts + PLAIN.counts_per_k * (PLAIN.ground_temp_c + 7.5)
    on_track = ground_to_image(THERMAL, Pose(0.0, 0.0, ALTITUDE_M))
    off_track = ground_to_image(THERMAL, Pose(5.0, 0.0, ALTITUDE_M))
    edges = [_left_edge_px(render_view(h, SIZE, [tracker], "thermal", CLEAN, scene=PLAIN),
                           level) for h in (on_track, off_track)]
    gsd = ALTITUDE_M / THERMAL.focal_px
    # flown 5 m east, the row moves 5 m to the left of the frame: 166.7 px at 3 cm/px
    assert edges[1] - edges[0] == pytest.approx(-5.0 / gsd, abs=0.5)
    expected = [float((h @ [-1.2, 0.0, 1.0])[0] / (h @ [-1.2, 0.0, 1.0])[2]) - 0.5
                for h in (on_track, off_track)]
    assert edges == pytest.approx(expected, abs=0.5)


def test_overlapping_frames_see_the_same_ground_and_tables() -> None:
    """The ground's texture and every table's look are properties of the world: two frames
    a whole number of pixels apart agree pixel for pixel where they overlap."""
    gsd = ALTITUDE_M / RGB_640.focal_px
    shift_px = 150
    tables = [rectangle(-4.0, 0.0, 30.0, 4.02, 90.0), rectangle(6.0, 3.0, 30.0, 4.02, 90.0)]
    scene = ViewScene(world_seed=7, ground="grass")
    frames = [render_view(ground_to_image(RGB_640, Pose(east, 0.0, ALTITUDE_M)), SIZE, tables,
                          "rgb", CLEAN, seed=3, scene=scene).astype(int)
              for east in (0.0, shift_px * gsd)]
    margin = 4  # the optics reach past the frame's edge
    first = frames[0][margin:-margin, shift_px + margin:-margin]
    second = frames[1][margin:-margin, margin:-shift_px - margin]
    difference = np.abs(first - second)
    assert np.percentile(difference, 99.9) <= 1
    other_world = render_view(ground_to_image(RGB_640, Pose(0.0, 0.0, ALTITUDE_M)), SIZE,
                              tables, "rgb", CLEAN, seed=3,
                              scene=ViewScene(world_seed=8, ground="grass"))
    assert np.abs(other_world.astype(int) - frames[0]).mean() > 3


def test_the_same_arguments_give_the_same_frame() -> None:
    tables = [rectangle(0.0, 0.0, 20.0, 4.02, 80.0)]
    h = ground_to_image(RGB_640, Pose(1.0, 2.0, 30.0, heading_deg=10.0))
    a = render_view(h, SIZE, tables, "rgb", Defects(motion_px=3.0), seed=5)
    b = render_view(h, SIZE, tables, "rgb", Defects(motion_px=3.0), seed=5)
    c = render_view(h, SIZE, tables, "rgb", Defects(motion_px=3.0), seed=6)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)  # the sensor noise is the frame's own


def test_thermal_frames_are_raw_radiometric_counts() -> None:
    table = rectangle(0.0, 0.0, 20.0, 4.02, 90.0)
    h = ground_to_image(THERMAL, Pose(0.0, 0.0, ALTITUDE_M))
    scene = ViewScene(ground_temp_c=30.0, module_delta_k=12.0)
    counts = render_view(h, SIZE, [table], "thermal", seed=1, scene=scene)
    assert (counts.shape, counts.dtype) == ((512, 640), np.uint16)
    ground = scene.offset_counts + scene.counts_per_k * scene.ground_temp_c
    module = ground + scene.counts_per_k * scene.module_delta_k
    inside = table_mask(h, table, -3)
    assert np.median(counts[~table_mask(h, table, 25)]) == pytest.approx(ground, abs=150)
    assert np.median(counts[inside]) == pytest.approx(module, abs=60)
    assert int(counts.max()) < 2**14  # a 14-bit core's range
    preview = render_view(h, SIZE, [table], "thermal", seed=1, scene=scene, bits=8)
    assert preview.dtype == np.uint8 and preview.max() == 255


def test_hot_cells_are_real_anomalies_seen_by_every_frame() -> None:
    table = rectangle(0.0, 0.0, 30.0, 4.02, 90.0)
    sick = ViewScene(world_seed=3, hot_cell_fraction=0.01, diode_fraction=0.05)
    gsd = ALTITUDE_M / THERMAL.focal_px
    healthy = render_view(ground_to_image(THERMAL, Pose(0.0, 0.0, ALTITUDE_M)), SIZE, [table],
                          "thermal", CLEAN, scene=ViewScene(world_seed=3))
    views = [render_view(ground_to_image(THERMAL, Pose(east, 0.0, ALTITUDE_M)), SIZE, [table],
                         "thermal", CLEAN, scene=sick).astype(int) for east in (0.0, 60 * gsd)]
    assert views[0].max() > int(healthy.max()) + 4 * sick.counts_per_k
    hottest = np.unravel_index(np.argmax(views[0][:, 80:]), views[0][:, 80:].shape)
    assert views[1][hottest[0], hottest[1] + 80 - 60] == pytest.approx(
        views[0][hottest[0], hottest[1] + 80], abs=2)


@pytest.mark.parametrize(("depth", "across", "along"), [(4.02, 2, 25), (2.4, 1, 25),
                                                        (1.0, 1, 13)])
def test_modules_fill_the_table_in_portrait_when_it_is_deep_enough(
        depth: float, across: int, along: int) -> None:
    table = table_from_polygon(rectangle(10.0, 5.0, 25.5, depth, 33.0), ModuleSpec())
    assert (table.modules_across, table.modules_along) == (across, along)
    assert (table.length_m, table.depth_m) == pytest.approx((25.5, depth))


def test_modules_outside_a_non_rectangular_polygon_are_left_out() -> None:
    ell = np.array([[0.0, 0.0], [20.4, 0.0], [20.4, 4.02], [10.2, 4.02], [10.2, 2.0],
                    [0.0, 2.0]])  # the upper-left quarter of the rectangle is missing
    table = table_from_polygon(ell, ModuleSpec())
    assert table.present.shape == (2, 20)
    assert table.present.sum() == 30


@pytest.mark.parametrize(("homography", "message"), [
    (np.zeros((3, 3)), "singular"),
    (np.eye(2), "3×3"),
    (np.full((3, 3), np.nan), "finite"),
    (ground_to_image(THERMAL, Pose(0.0, 0.0, 30.0, pitch_deg=-10.0)), "horizon"),
])
def test_a_homography_that_does_not_see_the_ground_is_refused(homography: NDArray[np.float64],
                                                              message: str) -> None:
    with pytest.raises(ValueError, match=message):
        render_view(homography, SIZE, [], "thermal")


@pytest.mark.parametrize(("tables", "message"), [
    ([rectangle(0, 0, 10, 4, 0), np.array([[0.0, 0.0], [1.0, 1.0]])], "table 1: .*N >= 3"),
    ([np.array([[0.0, 0.0], [1.0, np.nan], [2.0, 0.0]])], "table 0: .*finite"),
    ([np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]])], "table 0: .*no area"),
    ([np.array([["a", "b"], ["c", "d"], ["e", "f"]])], "table 0:"),
])
def test_a_bad_table_polygon_is_refused_with_its_index(tables: list[NDArray[np.generic]],
                                                       message: str) -> None:
    h = ground_to_image(THERMAL, Pose(0.0, 0.0, ALTITUDE_M))
    with pytest.raises(ValueError, match=message):
        render_view(h, SIZE, tables, "thermal")  # type: ignore[arg-type]


@pytest.mark.parametrize(("size", "kind", "defects", "scene", "message"), [
    ((8, 8), "rgb", None, None, "out of range"),
    ((640.0, 512), "rgb", None, None, "whole pixels"),
    ((640, 512), "lidar", None, None, "kind"),
    ((640, 512), "thermal", Defects(exposure_ev=1.0), None, "rgb frames only"),
    ((640, 512), "rgb", None, ViewScene(ground="snow"), "ground"),  # type: ignore[arg-type]
    ((640, 512), "rgb", None, ViewScene(sun_elevation_deg=0.0), "sun_elevation"),
])
def test_bad_arguments_are_refused(size: tuple[int, int], kind: str, defects: Defects | None,
                                   scene: ViewScene | None, message: str) -> None:
    h = ground_to_image(RGB_640, Pose(0.0, 0.0, ALTITUDE_M))
    with pytest.raises(ValueError, match=message):
        render_view(h, size, [], kind, defects, scene=scene)  # type: ignore[arg-type]
