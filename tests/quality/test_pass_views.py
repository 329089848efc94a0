"""Thermal frames shot along a tracker plan's pass: the clean one passes, smeared ones fail.

The view is capture 6 of the first line of the example tracker plant's second section, as
`pvswarm plan PLANT --camera thermal-640 --gsd-cm 3` plans it, 13 cm and 0.15 degrees
off: the rows run down the image's columns, and a table's edge lies just past a tile
border. The former measure (tile borders not matched between its two scales) read the
tile of ground beside that edge as smeared and rejected the frame as partial blur.
"""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray

import quality
from bench.quality_sets import CAMERAS, pass_plans, projector
from quality import frames, sharpness
from quality.synth import render_view
from quality.synth.dataset import blur_part

CAMERA = CAMERAS["thermal"]
POSE = {"east_m": -84.34, "north_m": 61.5, "up_m": 32.5, "heading_deg": 180.15,
        "pitch_deg": -90.0, "roll_deg": 0.0}


@pytest.fixture(scope="module")
def clean_view() -> NDArray[np.uint16]:
    (tracker,) = pass_plans(plants=["tracker"])
    frame = render_view(projector(CAMERA)(**POSE), (CAMERA.width_px, CAMERA.height_px),
                        tracker.tables, "thermal", seed=1)
    return np.asarray(frame, np.uint16)


def test_a_clean_pass_view_with_an_edge_at_a_tile_border_passes(
        clean_view: NDArray[np.uint16]) -> None:
    grey = frames.working(clean_view, "thermal").grey
    former = sharpness.measure(grey, min_tile_energy=sharpness.MIN_TILE_ENERGY_THERMAL,
                               tile_quantile=sharpness.TILE_QUANTILE_THERMAL, spread=False)
    limit = quality.defaults("thermal").min_sharpness
    # the case this guards: the former measure failed it as partial blur
    assert former.score < limit
    assert former.kind_of_blur(limit).startswith("partial blur")
    report = quality.assess(clean_view, "thermal")
    assert report.ok, report.reasons


@pytest.mark.parametrize(("length_px", "angle_deg", "fraction"),
                         [(8.0, 0.0, 0.5), (12.0, 0.0, 0.4), (8.0, 45.0, 0.5)])
def test_the_same_view_partly_smeared_fails(clean_view: NDArray[np.uint16], length_px: float,
                                            angle_deg: float, fraction: float) -> None:
    report = quality.assess(blur_part(clean_view, length_px, angle_deg, fraction), "thermal")
    assert not report.ok
    assert any("blur" in r for r in report.reasons), report.reasons
