"""Labelled captures rendered from real table geometry, for benchmarks, tests and calibration.

Each frame is a view of a generated plant (`quality.synth.plants`) from a pose a survey
flight has: over the plant, heading along the rows (sometimes across), a few degrees off
nadir, at an altitude drawn from `altitudes_m`. The caller turns a pose into the
homography, so this module needs no camera model: `project(east_m=, north_m=, up_m=,
heading_deg=, pitch_deg=, roll_deg=)` returns the 3×3 ground-to-image matrix (for example
`survey.projection.ground_to_image(camera, Pose(**pose))`).

`labelled_pass_views` shoots where a flight plan's passes put their captures instead
(nadir, along the rows, at the planned altitude, with small position and yaw errors): the
caller gives the plans' tables and capture poses (`PassPlan`, e.g. from
`survey.planner.plan_coverage`), so this module needs no planner either.

Good frames carry a flight's nuisances and bad frames one clear defect, drawn exactly as
the generic labelled set draws them (`quality.synth.dataset`: the same guard bands, the
strengths in working pixels).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from quality.frames import RGB_WORKING_PX, THERMAL_WORKING_PX
from quality.synth.dataset import (
    GUARD_BANDS,
    RGB_DEFECTS,
    THERMAL_DEFECTS,
    LabelledFrame,
    bad_defects,
    blur_part,
    frame_px_per_working_px,
    good_defects,
)
from quality.synth.plants import Plant, random_plant
from quality.synth.render import Kind
from quality.synth.view import ViewScene, render_view

Project = Callable[..., NDArray[np.float64]]

GROUNDS = ("grass", "gravel", "soil")
GROUND_SHARES = (0.5, 0.2, 0.3)  # arid sites on bare soil or sand are common
WORLDS = 6                 # distinct plants per labelled set
ACROSS_ROWS = 0.15         # share of frames flown across the rows
MAX_OFF_NADIR_DEG = 8.0
MAX_ROLL_DEG = 2.0
PLANT_REACH = 1.0          # frame centres reach the plant's edge (edge modules need it)
PASS_POSITION_M = 1.0      # pass views: how far a shot may be off its planned position
PASS_YAW_DEG = 3.0         # and off the pass's heading


def random_view_scene(kind: Kind, rng: np.random.Generator) -> ViewScene:
    """A plant's look: ground, sun, optics and (thermal) temperatures and anomalies."""
    thermal = kind == "thermal"
    return ViewScene(
        world_seed=int(rng.integers(0, 2**31)),
        ground=str(rng.choice(GROUNDS, p=GROUND_SHARES)),  # type: ignore[arg-type]
        sun_azimuth_deg=float(rng.uniform(90.0, 270.0)),
        sun_elevation_deg=float(rng.uniform(35.0, 70.0)),
        table_height_m=float(rng.uniform(0.8, 2.0)),
        shadow_depth=float(rng.uniform(0.3, 0.7)),
        ground_temp_c=float(rng.uniform(15.0, 40.0)),
        module_delta_k=float(rng.uniform(5.0, 20.0)),
        hot_cell_fraction=float(rng.uniform(0.0, 0.003)) if thermal else 0.0,
        diode_fraction=float(rng.uniform(0.0, 0.02)) if thermal else 0.0,
        optics_sigma=float(rng.uniform(0.7, 1.1) if thermal else rng.uniform(0.5, 0.9)),
    )


def random_pose(plant: Plant, rng: np.random.Generator,
                altitudes_m: tuple[float, float]) -> dict[str, float]:
    """A survey pose over `plant` (keyword arguments of `survey.projection.Pose`)."""
    extent = max(float(np.abs(np.concatenate(plant.tables)).max()), 1.0)
    heading = plant.row_heading_deg + (90.0 if rng.random() < ACROSS_ROWS else 0.0)
    heading += float(rng.choice([0.0, 180.0])) + float(rng.uniform(-3.0, 3.0))
    return {
        "east_m": float(rng.uniform(-1.0, 1.0)) * extent * PLANT_REACH,
        "north_m": float(rng.uniform(-1.0, 1.0)) * extent * PLANT_REACH,
        "up_m": float(rng.uniform(*altitudes_m)),
        "heading_deg": heading % 360.0,
        "pitch_deg": -90.0 + float(rng.uniform(0.0, MAX_OFF_NADIR_DEG)),
        "roll_deg": float(rng.uniform(-MAX_ROLL_DEG, MAX_ROLL_DEG)),
    }


def _labelled(kind: Kind, args: tuple[NDArray[np.float64], tuple[int, int],
                                     Sequence[NDArray[np.float64]], Kind],
              scene: ViewScene, rng: np.random.Generator, *, px: float,
              good_fraction: float) -> LabelledFrame:
    """One labelled frame of the view `args` (homography, size, tables, kind): good with a
    flight's nuisances, or bad with one defect (drawn as `quality.synth.dataset` does)."""
    defects = RGB_DEFECTS if kind == "rgb" else THERMAL_DEFECTS
    frame_seed = int(rng.integers(0, 2**31))
    if rng.random() < good_fraction:
        good = render_view(*args, good_defects(kind, rng, px), seed=frame_seed, scene=scene)
        return LabelledFrame(good, kind, True, "none", 0.0, frame_seed)
    defect = defects[int(rng.integers(0, len(defects)))]
    if defect == "partial_motion_px":
        strength = float(rng.uniform(GUARD_BANDS[defect][1], 25.0))
        frame = blur_part(render_view(*args, seed=frame_seed, scene=scene),
                          strength * px, float(rng.uniform(0.0, 180.0)),
                          float(rng.uniform(0.4, 0.6)))
    else:
        d, strength = bad_defects(kind, defect, rng, px)
        frame = render_view(*args, d, seed=frame_seed, scene=scene)
    return LabelledFrame(frame, kind, False, defect, strength, frame_seed)


def labelled_views(kind: Kind, count: int, project: Project, size: tuple[int, int], *,
                   altitudes_m: tuple[float, float], seed: int = 0,
                   good_fraction: float = 0.5, plants: int = WORLDS,
                   ) -> Iterator[LabelledFrame]:
    """`count` labelled views of `kind` and `size` (width, height) over `plants` generated
    plants, the same for the same arguments. `project` maps a pose to its homography (see
    the module docstring)."""
    rng = np.random.default_rng([seed, 2 if kind == "rgb" else 3])
    worlds = [(random_plant(rng), random_view_scene(kind, rng)) for _ in range(plants)]
    working = RGB_WORKING_PX if kind == "rgb" else THERMAL_WORKING_PX
    px = frame_px_per_working_px(*size, working)
    for _ in range(count):
        plant, scene = worlds[int(rng.integers(0, len(worlds)))]
        frame_scene = replace(scene, optics_sigma=random_view_scene(kind, rng).optics_sigma)
        homography = project(**random_pose(plant, rng, altitudes_m))
        yield _labelled(kind, (homography, size, plant.tables, kind), frame_scene, rng,
                        px=px, good_fraction=good_fraction)


@dataclass(frozen=True)
class PassPlan:
    """A flight plan's view of a plant: its table outlines (ENU metres) and its planned
    captures, each (east_m, north_m, up_m, heading_deg) of the camera at the shot."""

    tables: tuple[NDArray[np.float64], ...]
    captures: tuple[tuple[float, float, float, float], ...]


def pass_pose(capture: tuple[float, float, float, float], rng: np.random.Generator,
              position_m: float = PASS_POSITION_M, yaw_deg: float = PASS_YAW_DEG,
              ) -> dict[str, float]:
    """The pose of a planned capture as flown: nadir, the pass flown either way, off by
    up to `position_m` in east and north and `yaw_deg` in heading."""
    east, north, up, heading = capture
    heading += float(rng.choice([0.0, 180.0])) + float(rng.uniform(-yaw_deg, yaw_deg))
    return {
        "east_m": east + float(rng.uniform(-position_m, position_m)),
        "north_m": north + float(rng.uniform(-position_m, position_m)),
        "up_m": up,
        "heading_deg": heading % 360.0,
        "pitch_deg": -90.0,
        "roll_deg": 0.0,
    }


def labelled_pass_views(kind: Kind, count: int, project: Project, size: tuple[int, int],
                        plans: Sequence[PassPlan], *, seed: int = 0,
                        good_fraction: float = 0.5, scenes: int = WORLDS,
                        position_m: float = PASS_POSITION_M, yaw_deg: float = PASS_YAW_DEG,
                        ) -> Iterator[LabelledFrame]:
    """`count` labelled views of `kind` shot where `plans` put their captures (`pass_pose`):
    what a pass along the rows sees, rows filling the frame in stripes, unlike the random
    poses of `labelled_views`. `scenes` looks (`random_view_scene`) are shared out over
    the plans; `position_m` and `yaw_deg` bound the pose errors. The same for the same
    arguments."""
    if not plans or not all(p.captures for p in plans):
        raise ValueError("labelled_pass_views needs plans with captures")
    rng = np.random.default_rng([seed, 4 if kind == "rgb" else 5])
    worlds = [(plans[i % len(plans)], random_view_scene(kind, rng))
              for i in range(max(scenes, len(plans)))]
    working = RGB_WORKING_PX if kind == "rgb" else THERMAL_WORKING_PX
    px = frame_px_per_working_px(*size, working)
    for _ in range(count):
        plan, scene = worlds[int(rng.integers(0, len(worlds)))]
        frame_scene = replace(scene, optics_sigma=random_view_scene(kind, rng).optics_sigma)
        capture = plan.captures[int(rng.integers(0, len(plan.captures)))]
        homography = project(**pass_pose(capture, rng, position_m, yaw_deg))
        yield _labelled(kind, (homography, size, plan.tables, kind), frame_scene, rng,
                        px=px, good_fraction=good_fraction)
