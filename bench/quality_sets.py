"""Labelled sets for the capture-quality benchmark, judged before and after the soft-ground
fix of the sharpness measure (in colour frames, tiles with under 10 % of the strongest
tile's structure no longer vote, and `min_sharpness` went from 0.85 to 0.875; thermal is
unchanged), in the same run.

Rendered sets are views of generated plants (`quality.synth.viewset`) through the
cameras of `survey.camera`; their homographies come from
`survey.projection.ground_to_image`, as the simulation's will.
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

import quality
from quality import frames, sharpness
from quality.synth.dataset import LabelledFrame
from quality.synth.viewset import Project
from survey.camera import PRESETS, CameraModel
from survey.projection import Pose, ground_to_image

#: the defaults before the fix
FORMER_MIN_SHARPNESS = {"rgb": 0.85, "thermal": 0.45}
#: a visual camera with the thermal core's optics (640×512, 12 µm, 13 mm)
RGB_640 = CameraModel("rgb-640", "rgb", 640, 512, 12.0, 13.0, 1.0)
CAMERAS = {"rgb": RGB_640, "thermal": PRESETS["thermal-640"]}
ALTITUDES_M = (25.0, 50.0)  # 2.3-4.6 cm/px with these optics


def projector(camera: CameraModel) -> Project:
    """Pose keywords (those of `survey.projection.Pose`) to the camera's homography."""
    def project(**pose: float) -> NDArray[np.float64]:
        return ground_to_image(camera, Pose(**pose))
    return project


@dataclass(frozen=True)
class Judged:
    ok: bool           # the label
    defect: str
    before: bool       # rejected by the former measure and thresholds
    after: bool        # rejected by the current ones


def judge(items: Iterable[LabelledFrame]) -> list[Judged]:
    out = []
    for it in items:
        scores = quality.scores_of(it.frame, it.kind)
        t = quality.defaults(it.kind)
        grey = frames.working(it.frame, it.kind).grey
        floor = (sharpness.FORMER_MIN_TILE_ENERGY if it.kind == "rgb"
                 else sharpness.MIN_TILE_ENERGY_THERMAL)
        former = sharpness.measure(grey, min_tile_energy=floor)
        before = replace(t, min_sharpness=FORMER_MIN_SHARPNESS[it.kind])
        out.append(Judged(it.ok, it.defect,
                          bool(before.violations({**scores, "sharpness": former.score})),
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
