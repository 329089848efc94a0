"""Bad arrays get a clear ValueError; edge values and odd layouts do not crash."""

from __future__ import annotations

import math

import numpy as np
import pytest

import quality
from quality.synth import render


@pytest.mark.parametrize(
    ("frame", "kind", "message"),
    [
        (np.zeros((0, 0, 3), np.uint8), "rgb", "empty"),
        (np.zeros((0, 640), np.uint16), "thermal", "empty"),
        (np.zeros((1, 1, 3), np.uint8), "rgb", "too small"),
        (np.zeros((1, 1), np.uint16), "thermal", "too small"),
        (np.zeros((31, 640), np.uint16), "thermal", "too small"),
        (np.zeros((64, 64, 3), np.float32), "rgb", "uint8"),
        (np.zeros((64, 64, 3), np.uint16), "rgb", "uint8"),
        (np.zeros((64, 64), np.float32), "thermal", "uint8 or uint16"),
        (np.zeros((64, 64), np.int32), "thermal", "uint8 or uint16"),
        (np.zeros((64, 64), bool), "thermal", "uint8 or uint16"),
        (np.zeros((64, 64), np.uint8), "rgb", "H×W×3"),
        (np.zeros((64, 64, 4), np.uint8), "rgb", "H×W×3"),
        (np.zeros((64, 64, 3), np.uint16), "thermal", "single-channel"),
        (np.zeros((2, 64, 64), np.uint16)[None], "thermal", "single-channel"),
        ([[0] * 64] * 64, "thermal", "numpy array"),
        (np.zeros((64, 64), np.uint16), "infrared", "kind"),
    ],
)
def test_bad_frames_raise_a_clear_value_error(frame: object, kind: str, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        quality.assess(frame, kind)  # type: ignore[arg-type]


def test_thresholds_of_the_other_kind_are_refused() -> None:
    with pytest.raises(ValueError, match="RgbThresholds"):
        quality.assess(np.zeros((64, 64, 3), np.uint8), "rgb", quality.ThermalThresholds())


@pytest.mark.parametrize(
    ("fill", "reason"),
    [(0, "clipped at the bottom"), (65535, "saturated sensor"), (30000, "flat frame")],
)
def test_constant_16_bit_frames_are_rejected_for_what_they_are(fill: int, reason: str) -> None:
    report = quality.assess(np.full((512, 640), fill, np.uint16), "thermal")
    assert not report.ok
    assert any(r.startswith(reason) for r in report.reasons), report.reasons
    assert all(math.isfinite(v) for v in report.scores.values())


def test_16_bit_extremes_in_one_frame_give_finite_scores() -> None:
    frame = np.zeros((512, 640), np.uint16)
    frame[::2, ::2] = 65535
    frame[:, :320] = 65535
    report = quality.assess(frame, "thermal")
    assert all(math.isfinite(v) for v in report.scores.values())
    assert not report.ok  # half the frame piled up on the top count


def test_a_half_saturated_rgb_frame_is_overexposed() -> None:
    frame = np.zeros((480, 640, 3), np.uint8)
    frame[:, 320:] = 255
    report = quality.assess(frame, "rgb")
    assert not report.ok
    assert any("overexposed" in r for r in report.reasons)


def test_views_single_channel_axis_and_8_bit_thermal_are_accepted() -> None:
    counts = render("thermal", 640, 512, seed=3)
    reference = quality.assess(counts, "thermal")
    assert reference.ok, reference.reasons
    assert quality.assess(counts[:, :, None], "thermal").scores == reference.scores
    flipped = quality.assess(counts[::-1, ::-1], "thermal")  # a negative-stride view
    assert flipped.ok
    assert abs(flipped.scores["sharpness"] - reference.scores["sharpness"]) < 0.05
    preview = render("thermal", 640, 512, seed=3, bits=8)
    assert preview.dtype == np.uint8
    assert quality.assess(preview, "thermal").ok
    colour = render("rgb", 640, 480, seed=3)
    assert quality.assess(np.asfortranarray(colour), "rgb").scores == \
        quality.assess(colour, "rgb").scores
