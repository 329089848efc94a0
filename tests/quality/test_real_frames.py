"""The real PV frames in data/pv-images: sharp, well exposed, no glare — and their
degraded copies (blur or glare applied in code at realistic strengths) must fail."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from numpy.typing import NDArray

import quality
from quality.io import read_frame
from tests.quality.conftest import (
    REAL_RGB,
    REAL_THERMAL_PREVIEW,
    REAL_THERMAL_RAW,
    blur_counts,
    blur_rgb,
    glare_rgb,
)

# The RGB frame is 1280 px wide, scored at 1000: working pixels × 1.28 = frame pixels.
RGB_PX = 1.28


@pytest.mark.parametrize("path", [REAL_RGB, *REAL_THERMAL_RAW, REAL_THERMAL_PREVIEW],
                         ids=lambda p: p.name)
def test_every_real_frame_passes(path: object) -> None:
    frame = read_frame(path)  # type: ignore[arg-type]
    report = quality.assess(frame.pixels, frame.kind)
    assert report.ok, report.reasons


def test_kinds_of_the_real_frames_are_detected() -> None:
    assert read_frame(REAL_RGB).kind == "rgb"
    assert [read_frame(p).kind for p in REAL_THERMAL_RAW] == ["thermal", "thermal"]
    preview = read_frame(REAL_THERMAL_PREVIEW)  # grey stored as three equal channels
    assert (preview.kind, preview.pixels.dtype, preview.pixels.ndim) == ("thermal", np.uint8, 2)


def test_white_module_frames_gaps_and_targets_are_not_glare(real_rgb: NDArray[np.uint8]) -> None:
    hsv = cv2.cvtColor(real_rgb, cv2.COLOR_BGR2HSV)
    naive = float(np.mean((hsv[:, :, 2] >= 250) & (hsv[:, :, 1] <= 30)))
    assert naive > 0.01  # the trap is there: a plain bright/low-saturation mask fires
    report = quality.assess(real_rgb, "rgb")
    assert report.scores["glare_area"] == 0.0
    assert report.ok


@pytest.mark.parametrize(
    "blur",
    [dict(motion=8 * RGB_PX), dict(motion=8 * RGB_PX, angle=90.0),
     dict(motion=8 * RGB_PX, angle=45.0), dict(defocus=3 * RGB_PX)],
    ids=["motion-8px-horizontal", "motion-8px-vertical", "motion-8px-diagonal", "defocus-3px"],
)
def test_the_real_rgb_frame_blurred_fails(real_rgb: NDArray[np.uint8],
                                          blur: dict[str, float]) -> None:
    report = quality.assess(blur_rgb(real_rgb, **blur), "rgb")
    assert not report.ok
    assert any("blur" in r for r in report.reasons), report.reasons


@pytest.mark.parametrize(("x", "y", "radius", "intensity"),
                         [(0.45, 0.25, 0.02, 3.0), (0.3, 0.6, 0.03, 4.0), (0.8, 0.2, 0.015, 6.0)])
def test_the_real_rgb_frame_with_sun_glare_fails(real_rgb: NDArray[np.uint8], x: float,
                                                 y: float, radius: float,
                                                 intensity: float) -> None:
    report = quality.assess(glare_rgb(real_rgb, x, y, radius, intensity), "rgb")
    assert not report.ok
    assert any(r.startswith("sun glare") for r in report.reasons), report.reasons


@pytest.mark.parametrize(
    "blur",
    [dict(motion=8.0), dict(motion=8.0, angle=90.0), dict(defocus=4.0)],
    ids=["motion-8px-horizontal", "motion-8px-vertical", "defocus-4px"],
)
def test_the_real_raw_thermal_frames_blurred_fail(real_thermal_raw: list[NDArray[np.uint16]],
                                                  blur: dict[str, float]) -> None:
    for counts in real_thermal_raw:
        report = quality.assess(blur_counts(counts, **blur), "thermal")
        assert not report.ok
        assert any("blur" in r for r in report.reasons), report.reasons


def test_a_real_thermal_frame_with_a_saturated_region_fails(
        real_thermal_raw: list[NDArray[np.uint16]]) -> None:
    counts = real_thermal_raw[0].copy()
    ceiling = np.quantile(counts, 0.9)  # the hottest 10 % past the sensor's range
    report = quality.assess(np.minimum(counts, ceiling).astype(np.uint16), "thermal")
    assert not report.ok
    assert any(r.startswith("saturated sensor") for r in report.reasons)


def test_a_real_thermal_frame_replaced_by_its_noise_is_flat(
        real_thermal_raw: list[NDArray[np.uint16]]) -> None:
    counts = real_thermal_raw[0]
    rng = np.random.default_rng(0)
    cap = rng.normal(float(counts.mean()), 3.0, counts.shape)  # lens cap: noise only
    report = quality.assess(np.clip(cap, 0, 65535).astype(np.uint16), "thermal")
    assert not report.ok
    assert any(r.startswith("flat frame") for r in report.reasons)
