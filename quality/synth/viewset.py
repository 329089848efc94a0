"""Labelled captures rendered from real table geometry, for benchmarks, tests and calibration.

Each frame is a view of a generated plant (`quality.synth.plants`) from a pose a survey
flight has: over the plant, heading along the rows (sometimes across), a few degrees off
nadir, at an altitude drawn from `altitudes_m`. The caller turns a pose into the
homography, so this module needs no camera model: `project(east_m=, north_m=, up_m=,
heading_deg=, pitch_deg=, roll_deg=)` returns the 3×3 ground-to-image matrix (for example
`survey.projection.ground_to_image(camera, Pose(**pose))`).

Good frames carry a flight's nuisances and bad frames one clear defect, drawn exactly as
the generic labelled set draws them (`quality.synth.dataset`: the same guard bands, the
strengths in working pixels).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import replace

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


def labelled_views(kind: Kind, count: int, project: Project, size: tuple[int, int], *,
                   altitudes_m: tuple[float, float], seed: int = 0,
                   good_fraction: float = 0.5, plants: int = WORLDS,
                   ) -> Iterator[LabelledFrame]:
    """`count` labelled views of `kind` and `size` (width, height) over `plants` generated
    plants, the same for the same arguments. `project` maps a pose to its homography (see
    the module docstring)."""
    rng = np.random.default_rng([seed, 2 if kind == "rgb" else 3])
    worlds = [(random_plant(rng), random_view_scene(kind, rng)) for _ in range(plants)]
    defects = RGB_DEFECTS if kind == "rgb" else THERMAL_DEFECTS
    working = RGB_WORKING_PX if kind == "rgb" else THERMAL_WORKING_PX
    px = frame_px_per_working_px(*size, working)
    for _ in range(count):
        plant, scene = worlds[int(rng.integers(0, len(worlds)))]
        frame_scene = replace(scene, optics_sigma=random_view_scene(kind, rng).optics_sigma)
        homography = project(**random_pose(plant, rng, altitudes_m))
        frame_seed = int(rng.integers(0, 2**31))
        args = (homography, size, plant.tables, kind)
        if rng.random() < good_fraction:
            good = render_view(*args, good_defects(kind, rng, px), seed=frame_seed,
                               scene=frame_scene)
            yield LabelledFrame(good, kind, True, "none", 0.0, frame_seed)
            continue
        defect = defects[int(rng.integers(0, len(defects)))]
        if defect == "partial_motion_px":
            strength = float(rng.uniform(GUARD_BANDS[defect][1], 25.0))
            frame = blur_part(render_view(*args, seed=frame_seed, scene=frame_scene),
                              strength * px, float(rng.uniform(0.0, 180.0)),
                              float(rng.uniform(0.4, 0.6)))
        else:
            d, strength = bad_defects(kind, defect, rng, px)
            frame = render_view(*args, d, seed=frame_seed, scene=frame_scene)
        yield LabelledFrame(frame, kind, False, defect, strength, frame_seed)
