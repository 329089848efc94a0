"""Labelled sets for the capture-quality benchmark, judged before and after the tile-border
fix of the sharpness measure (the fine derivatives' energy spread across tile borders as
the coarse ones' is: `quality.sharpness._energy`), with the default thresholds, in the
same run.

Rendered sets are views of generated plants (`quality.synth.viewset`) through the
cameras of `survey.camera`; their homographies come from
`survey.projection.ground_to_image`, as the simulation's do. Pass views are shot where
`survey.planner` puts the captures of the example plants (`pass_plans`).
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

import quality
from quality import frames, sharpness
from quality.synth.dataset import LabelledFrame
from quality.synth.viewset import PassPlan, Project
from survey.camera import PRESETS, CameraModel
from survey.planner import PlanSettings, plan_coverage
from survey.plant import plant_from_geojson
from survey.projection import Pose, ground_to_image
from survey.synth import EXAMPLES

#: a visual camera with the thermal core's optics (640×512, 12 µm, 13 mm)
RGB_640 = CameraModel("rgb-640", "rgb", 640, 512, 12.0, 13.0, 1.0)
CAMERAS = {"rgb": RGB_640, "thermal": PRESETS["thermal-640"]}
ALTITUDES_M = (25.0, 50.0)  # 2.3-4.6 cm/px with these optics
PASS_PLANTS = ("fixed-tilt", "tracker")  # `survey.synth` examples
PASS_GSD_M = 0.03  # module-level thermal inspection (32.5 m with thermal-640)
#: heading errors of the pass views: none (an autopilot holding the pass's heading, as the
#: stub does: rows stay parallel to the image's columns) and up to 3 degrees
PASS_YAW_ERRORS_DEG = (0.0, 3.0)


def projector(camera: CameraModel) -> Project:
    """Pose keywords (those of `survey.projection.Pose`) to the camera's homography."""
    def project(**pose: float) -> NDArray[np.float64]:
        return ground_to_image(camera, Pose(**pose))
    return project


def pass_plans(camera: CameraModel = PRESETS["thermal-640"], gsd_m: float = PASS_GSD_M,
               plants: Sequence[str] = PASS_PLANTS) -> list[PassPlan]:
    """The example `plants` planned as `pvswarm plan PLANT --camera thermal-640 --gsd-cm 3`
    plans them: their tables and every planned capture's pose."""
    out = []
    for name in plants:
        plan = plan_coverage(plant_from_geojson(EXAMPLES[name]()), camera,
                             PlanSettings(gsd_m=gsd_m))
        tables = tuple(np.asarray(part.exterior.coords[:-1], np.float64)
                       for target in plan.targets
                       for part in getattr(target.enu, "geoms", [target.enu]))
        captures = tuple((float(e), float(n), plan.altitude_m, p.heading_deg)
                         for p in plan.passes for e, n in p.capture_points())
        out.append(PassPlan(tables, captures))
    return out


@dataclass(frozen=True)
class Judged:
    ok: bool           # the label
    defect: str
    before: bool       # rejected with the former measure (tile borders not matched)
    after: bool        # rejected by the current one


def judge(items: Iterable[LabelledFrame]) -> list[Judged]:
    out = []
    for it in items:
        scores = quality.scores_of(it.frame, it.kind)
        t = quality.defaults(it.kind)
        grey = frames.working(it.frame, it.kind).grey
        thermal = it.kind == "thermal"
        former = sharpness.measure(
            grey,
            min_tile_energy=(sharpness.MIN_TILE_ENERGY_THERMAL if thermal
                             else sharpness.MIN_TILE_ENERGY_RGB),
            tile_quantile=(sharpness.TILE_QUANTILE_THERMAL if thermal
                           else sharpness.TILE_QUANTILE_RGB),
            spread=False)
        out.append(Judged(it.ok, it.defect,
                          bool(t.violations({**scores, "sharpness": former.score})),
                          bool(t.violations(scores))))
    return out


def _rate(hits: Sequence[bool]) -> str:
    return f"{np.mean(hits):.3f} ({sum(hits)}/{len(hits)})" if hits else "-"


def report(name: str, judged: Sequence[Judged], seconds: float) -> None:
    """False-reject rate on the good frames and recall on the bad ones, before -> after,
    overall and per defect, with the numbers of frames."""
    good = [j for j in judged if j.ok]
    bad = [j for j in judged if not j.ok]
    print(f"  {name}: {len(judged)} frames ({len(good)} good, {len(bad)} bad) "
          f"[{seconds:.0f} s]")
    print(f"      false rejects  {_rate([j.before for j in good]):>17s} -> "
          f"{_rate([j.after for j in good])}")
    print(f"      recall         {_rate([j.before for j in bad]):>17s} -> "
          f"{_rate([j.after for j in bad])}")
    for defect in sorted({j.defect for j in bad}):
        picked = [j for j in bad if j.defect == defect]
        print(f"        {defect:18s} {_rate([j.before for j in picked]):>15s} -> "
              f"{_rate([j.after for j in picked])}")


def timed(items: Iterable[LabelledFrame]) -> tuple[list[Judged], float]:
    started = time.perf_counter()
    judged = judge(items)
    return judged, time.perf_counter() - started
