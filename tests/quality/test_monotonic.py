"""Scores move the right way as a defect gets stronger."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import quality
from quality.synth import Defects, Glare, render


def _scores(kind: str, seed: int, **defects: object) -> dict[str, float]:
    size = (800, 600) if kind == "rgb" else (640, 512)
    frame = render(kind, *size, seed=seed, defects=Defects(**defects))  # type: ignore[arg-type]
    return quality.assess(frame, kind).scores  # type: ignore[arg-type]


def _non_increasing(values: list[float], slack: float = 0.02) -> bool:
    return all(b <= a + slack for a, b in itertools.pairwise(values))


@pytest.mark.parametrize("kind", ["rgb", "thermal"])
@pytest.mark.parametrize("seed", [11, 12])
def test_more_motion_blur_means_lower_sharpness(kind: str, seed: int) -> None:
    sharpness = [_scores(kind, seed, motion_px=n, motion_angle_deg=30.0)["sharpness"]
                 for n in (0.0, 2.0, 4.0, 6.0, 8.0)]
    assert _non_increasing(sharpness), sharpness
    assert sharpness[-1] < sharpness[0] - 0.2, sharpness


@pytest.mark.parametrize("kind", ["rgb", "thermal"])
def test_long_motion_blur_stays_rejected(kind: str) -> None:
    # A box-shaped smear of a periodic cell grid can regain a little contrast once it
    # is longer than a cell (here ~8-16 px), but never enough to pass.
    limit = quality.defaults(kind).min_sharpness
    for length in (10.0, 12.0, 16.0, 24.0, 32.0):
        assert _scores(kind, 11, motion_px=length, motion_angle_deg=30.0)["sharpness"] < limit


@pytest.mark.parametrize("kind", ["rgb", "thermal"])
def test_more_defocus_means_lower_sharpness(kind: str) -> None:
    radii = [0.0, 1.5, 3.0, 5.0]
    sharpness = [_scores(kind, 21, defocus_px=r)["sharpness"] for r in radii]
    assert _non_increasing(sharpness), sharpness
    assert sharpness[-1] < sharpness[0] - 0.3, sharpness


def test_a_larger_glare_spot_covers_more_of_the_frame() -> None:
    areas = [_scores("rgb", 31, glare=(Glare(0.5, 0.5, r, 3.0),))["glare_area"]
             for r in (0.01, 0.02, 0.035, 0.05)]
    assert all(b > a for a, b in itertools.pairwise(areas)), areas


def test_a_brighter_glare_spot_covers_more_of_the_frame() -> None:
    areas = [_scores("rgb", 31, glare=(Glare(0.4, 0.6, 0.03, i),))["glare_area"]
             for i in (1.5, 3.0, 6.0)]
    assert all(b > a for a, b in itertools.pairwise(areas)), areas


def test_exposure_raises_brightness_and_clipped_highlights_monotonically() -> None:
    runs = [_scores("rgb", 41, exposure_ev=ev) for ev in (-3.0, -1.5, 0.0, 1.5, 3.0)]
    brightness = [s["brightness"] for s in runs]
    highlights = [s["clipped_high"] for s in runs]
    assert all(b > a for a, b in itertools.pairwise(brightness)), brightness
    assert all(b >= a for a, b in itertools.pairwise(highlights)), highlights


def test_a_more_saturated_sensor_has_more_pixels_at_the_top_count() -> None:
    clipped = [_scores("thermal", 51, saturated=f)["clipped_high"] for f in (0.05, 0.15, 0.3)]
    assert all(b > a for a, b in itertools.pairwise(clipped)), clipped
    assert np.allclose(clipped, [0.05, 0.15, 0.3], atol=0.02), clipped


def test_sensor_noise_alone_does_not_make_a_sharp_frame_fail() -> None:
    for netd in (0.05, 0.15, 0.3):
        frame = render("thermal", 640, 512, seed=61, defects=Defects(noise=netd))
        assert quality.assess(frame, "thermal").ok, netd
