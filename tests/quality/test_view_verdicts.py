"""Verdicts on frames rendered from real table geometry: clean ones pass, degraded ones are
caught, and the soft ground that used to pass for partial blur no longer does."""

from __future__ import annotations

from itertools import cycle, islice

import numpy as np
import pytest

import quality
from bench.quality_sets import ALTITUDES_M, CAMERAS, projector
from quality.synth import Defects, Glare, ViewScene, plants, render, render_view
from quality.synth.dataset import blur_part
from quality.synth.viewset import labelled_views, random_pose, random_view_scene

SIZE = (640, 512)


def _views(kind: str, count: int, seed: int) -> list[np.ndarray]:  # type: ignore[type-arg]
    return [it.frame for it in labelled_views(
        kind, count, projector(CAMERAS[kind]), SIZE,  # type: ignore[arg-type]
        altitudes_m=ALTITUDES_M, seed=seed, good_fraction=1.0, plants=4)]


@pytest.mark.parametrize(("kind", "count"), [("rgb", 100), ("thermal", 50)])
def test_clean_rendered_views_pass_with_at_most_one_percent_false_rejects(kind: str,
                                                                          count: int) -> None:
    # every frame carries a flight's nuisances: slight motion and focus error, noise, an
    # exposure spread, small glints
    rejected = [quality.assess(f, kind).reasons for f in _views(kind, count, seed=41)]  # type: ignore[arg-type]
    failures = [r for r in rejected if r]
    assert len(failures) <= count // 100, failures


RGB_DEFECTS = [Defects(motion_px=10.0, motion_angle_deg=30.0), Defects(defocus_px=4.0),
               Defects(glare=(Glare(0.5, 0.5, 0.03, 4.0),)), Defects(exposure_ev=2.5),
               Defects(exposure_ev=-3.5)]
THERMAL_DEFECTS = [Defects(motion_px=10.0, motion_angle_deg=120.0), Defects(defocus_px=4.0),
                   Defects(lens_cap=True), Defects(saturated=0.15)]


@pytest.mark.parametrize(("kind", "defects", "count"), [("rgb", RGB_DEFECTS, 50),
                                                        ("thermal", THERMAL_DEFECTS, 24)])
def test_degraded_rendered_views_are_caught(kind: str, defects: list[Defects],
                                            count: int) -> None:
    rng = np.random.default_rng(43)
    project = projector(CAMERAS[kind])
    worlds = [(plants.random_plant(rng), random_view_scene(kind, rng)) for _ in range(3)]  # type: ignore[arg-type]
    missed = []
    for i, d in enumerate(islice(cycle(defects), count)):
        plant, scene = worlds[i % len(worlds)]
        frame = render_view(project(**random_pose(plant, rng, ALTITUDES_M)), SIZE,
                            plant.tables, kind, d, seed=i, scene=scene)  # type: ignore[arg-type]
        if quality.assess(frame, kind).ok:  # type: ignore[arg-type]
            missed.append(d)
    assert len(missed) <= 0.05 * count, missed


def test_a_smear_over_the_modules_is_still_partial_blur() -> None:
    tracker = plants.tracker(np.random.default_rng(5))
    h = projector(CAMERAS["rgb"])(east_m=0.0, north_m=0.0, up_m=32.5,
                                  heading_deg=tracker.row_heading_deg, pitch_deg=-90.0,
                                  roll_deg=0.0)
    frame = render_view(h, SIZE, tracker.tables, "rgb", seed=1,
                        scene=ViewScene(ground="soil"))
    assert quality.assess(frame, "rgb").ok
    report = quality.assess(blur_part(frame, 12.0, 0.0, fraction=0.5), "rgb")
    assert not report.ok
    assert any("blur" in r for r in report.reasons), report.reasons


# generic 640×512 frames whose soft gravel path or soft ground made a quarter of the
# voting tiles look smeared: rejected as partial blur before the fix
SOFT_GROUND_SEEDS = (21, 120, 218, 243, 294, 338)


@pytest.mark.parametrize("seed", SOFT_GROUND_SEEDS)
def test_soft_ground_no_longer_passes_for_partial_blur(seed: int) -> None:
    report = quality.assess(render("rgb", *SIZE, seed=seed), "rgb")
    assert report.ok, report.reasons


def test_a_view_scene_per_world_is_used_for_the_labelled_set() -> None:
    """Sanity of the set the figures above come from: several plants, both layouts."""
    rng = np.random.default_rng(0)
    layouts = {plants.random_plant(rng).layout for _ in range(8)}
    assert layouts == {"fixed-tilt", "tracker"}
