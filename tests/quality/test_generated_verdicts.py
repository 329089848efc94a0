"""Verdicts and reasons on generated captures with one clear defect each."""

from __future__ import annotations

import pytest

import quality
from quality.synth import Defects, Glare, render
from quality.synth.dataset import blur_part, labelled_frames


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("kind", ["rgb", "thermal"])
def test_clean_captures_pass(kind: str, seed: int) -> None:
    size = (1000, 750) if kind == "rgb" else (640, 512)
    report = quality.assess(render(kind, *size, seed=100 + seed), kind)  # type: ignore[arg-type]
    assert report.ok, report.reasons
    assert report.reasons == []


RGB_CASES = [
    (Defects(motion_px=14.0), "motion blur (horizontal)"),
    (Defects(motion_px=14.0, motion_angle_deg=90.0), "motion blur (vertical)"),
    (Defects(defocus_px=6.0), "blur"),
    (Defects(glare=(Glare(0.5, 0.45, 0.03, 4.0),)), "sun glare"),
    (Defects(exposure_ev=3.0), "overexposed"),
    (Defects(exposure_ev=-4.0), "underexposed"),
]


@pytest.mark.parametrize(("defects", "reason"), RGB_CASES)
def test_rgb_defects_are_rejected_with_the_right_reason(defects: Defects, reason: str) -> None:
    report = quality.assess(render("rgb", 1000, 750, seed=7, defects=defects), "rgb")
    assert not report.ok
    assert any(reason in r for r in report.reasons), report.reasons


THERMAL_CASES = [
    (Defects(motion_px=12.0), "motion blur (horizontal)"),
    (Defects(defocus_px=5.0), "blur"),
    (Defects(lens_cap=True), "flat frame"),
    (Defects(saturated=0.2), "saturated sensor"),
]


@pytest.mark.parametrize(("defects", "reason"), THERMAL_CASES)
def test_thermal_defects_are_rejected_with_the_right_reason(defects: Defects,
                                                             reason: str) -> None:
    report = quality.assess(render("thermal", 640, 512, seed=8, defects=defects), "thermal")
    assert not report.ok
    # defocus is reported as blur; whether it reads as motion depends on the scene
    assert any(reason in r for r in report.reasons), report.reasons


@pytest.mark.parametrize("kind", ["rgb", "thermal"])
def test_a_half_smeared_frame_is_caught_as_partial_blur(kind: str) -> None:
    size = (1000, 750) if kind == "rgb" else (640, 512)
    frame = blur_part(render(kind, *size, seed=9), 16.0, 0.0, fraction=0.5)  # type: ignore[arg-type]
    report = quality.assess(frame, kind)  # type: ignore[arg-type]
    assert not report.ok
    assert any("blur" in r for r in report.reasons), report.reasons


@pytest.mark.parametrize(("kind", "size"), [("rgb", (1000, 750)), ("thermal", (640, 512))])
def test_a_small_labelled_set_is_judged_mostly_right(kind: str, size: tuple[int, int]) -> None:
    frames = list(labelled_frames(kind, 30, seed=5, sizes=(size,)))  # type: ignore[arg-type]
    assert {f.ok for f in frames} == {True, False}
    wrong = [(f.defect, round(f.strength, 3)) for f in frames
             if quality.assess(f.frame, f.kind).ok != f.ok]
    assert len(wrong) <= 2, wrong
