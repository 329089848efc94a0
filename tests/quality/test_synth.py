"""The synthetic generator: deterministic, the right pixels, defects under control."""

from __future__ import annotations

import numpy as np
import pytest

from quality.synth import Defects, Glare, render
from quality.synth.dataset import GUARD_BANDS, labelled_frames
from quality.synth.optics import disk_kernel, motion_kernel


@pytest.mark.parametrize("kind", ["rgb", "thermal"])
def test_the_same_seed_gives_the_same_frame(kind: str) -> None:
    d = Defects(motion_px=3.0, noise=0.01 if kind == "rgb" else 0.08)
    a = render(kind, 320, 240, seed=5, defects=d)  # type: ignore[arg-type]
    b = render(kind, 320, 240, seed=5, defects=d)  # type: ignore[arg-type]
    c = render(kind, 320, 240, seed=6, defects=d)  # type: ignore[arg-type]
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_frames_have_the_requested_size_and_dtype() -> None:
    assert render("rgb", 333, 222, seed=1).shape == (222, 333, 3)
    assert render("rgb", 333, 222, seed=1).dtype == np.uint8
    counts = render("thermal", 640, 512, seed=1)
    assert (counts.shape, counts.dtype) == ((512, 640), np.uint16)
    assert 1000 < int(np.median(counts)) < 60000  # raw counts, like the real frames
    assert render("thermal", 160, 120, seed=1, bits=8).dtype == np.uint8


def test_hot_cells_make_thermal_frames_hotter_somewhere() -> None:
    from quality.synth import random_scene
    from quality.synth.scene import Scene

    rng = np.random.default_rng(4)
    scene = random_scene(640, 512, rng, thermal=True)
    cool = Scene(**{**scene.__dict__, "hot_cells": 0, "diodes": 0})
    hot = Scene(**{**scene.__dict__, "hot_cells": 8, "diodes": 2})
    a = render("thermal", 640, 512, seed=4, scene=cool, defects=Defects(noise=0.0))
    b = render("thermal", 640, 512, seed=4, scene=hot, defects=Defects(noise=0.0))
    assert int(b.max()) > int(a.max())


def test_glare_saturates_a_spot_and_exposure_scales_the_frame() -> None:
    plain = render("rgb", 400, 300, seed=3).astype(int)
    glared = render("rgb", 400, 300, seed=3, defects=Defects(glare=(Glare(0.5, 0.5, 0.05, 5.0),)))
    assert glared[150, 200].min() == 255
    dark = render("rgb", 400, 300, seed=3, defects=Defects(exposure_ev=-2.0)).astype(int)
    assert dark.mean() < 0.7 * plain.mean()


def test_kernels_are_normalised_and_sized_by_the_defect() -> None:
    for length, angle in ((5.0, 0.0), (12.0, 33.0), (20.0, 90.0)):
        k = motion_kernel(length, angle)
        assert abs(float(k.sum()) - 1.0) < 1e-5
        extent = np.argwhere(k > 1e-4)
        span = np.hypot(*(extent.max(0) - extent.min(0)))
        assert length - 2 <= span <= length + 2
    disk = disk_kernel(4.0)
    assert abs(float(disk.sum()) - 1.0) < 1e-5 and disk.shape == (11, 11)


@pytest.mark.parametrize(
    ("kind", "defects", "message"),
    [
        ("thermal", Defects(glare=(Glare(0.5, 0.5),)), "rgb frames only"),
        ("thermal", Defects(exposure_ev=1.0), "rgb frames only"),
        ("rgb", Defects(lens_cap=True), "thermal frames only"),
        ("rgb", Defects(motion_px=-1.0), ">= 0"),
        ("thermal", Defects(saturated=1.5), "saturated"),
    ],
)
def test_defects_a_kind_cannot_have_are_refused(kind: str, defects: Defects, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        render(kind, 64, 64, defects=defects)  # type: ignore[arg-type]


def test_the_labelled_set_keeps_out_of_the_guard_bands() -> None:
    frames = list(labelled_frames("thermal", 40, seed=3))
    assert {f.ok for f in frames} == {True, False}
    for f in frames:
        if f.ok:
            assert f.defect == "none"
        elif f.defect in GUARD_BANDS:
            lo, hi = GUARD_BANDS[f.defect]
            assert (f.strength >= hi) if hi > lo else (f.strength <= hi)
    again = list(labelled_frames("thermal", 40, seed=3))
    assert all(np.array_equal(a.frame, b.frame) for a, b in zip(frames, again, strict=True))
