"""Labelled synthetic captures spanning defect strengths, for benchmarks, tests, calibration.

Strengths are given in working-resolution pixels (see `quality.frames`) and scaled to
each frame's size, so a label means the same at every resolution (a frame smaller than
the working size is scored as it is: a working pixel is then one of its pixels). Good
frames carry the nuisances a real flight has (sensor noise, exposure spread, slight motion and focus
error, ground targets and white structures); bad frames carry one clear defect. Between
the tolerable and the defective strength lies a guard band that is not generated: a
capture there is a judgement call, not a label (`GUARD_BANDS` documents them).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from quality.frames import RGB_WORKING_PX, THERMAL_WORKING_PX
from quality.synth import optics
from quality.synth.render import Defects, Glare, Kind, render

RGB_SIZES = ((1000, 750), (1280, 960), (1600, 1200), (1200, 800))
THERMAL_SIZES = ((640, 512),)

#: defect -> (largest strength in a good frame, smallest in a bad one), working pixels
#: (blur), EV (exposure), fraction of the long side (glare core sigma).
GUARD_BANDS: dict[str, tuple[float, float]] = {
    "motion_px": (2.0, 6.0),
    "defocus_px": (1.0, 3.0),
    "partial_motion_px": (2.0, 8.0),
    "glare_radius": (0.004, 0.015),
    "overexposure_ev": (0.6, 1.6),
    "underexposure_ev": (-0.8, -2.5),
    "saturated": (0.003, 0.04),
}


@dataclass(frozen=True)
class LabelledFrame:
    """One generated capture and whether a correct checker should accept it."""

    frame: NDArray[np.uint8 | np.uint16]
    kind: Kind
    ok: bool
    defect: str      # "none" for good frames
    strength: float  # in the units of GUARD_BANDS
    seed: int


def frame_px_per_working_px(width: int, height: int, working: int) -> float:
    """How many frame pixels one working pixel spans: frames are reduced to the working
    size, smaller ones scored as they are (`quality.frames`)."""
    return max(1.0, max(width, height) / working)


def good_defects(kind: Kind, rng: np.random.Generator, px: float) -> Defects:
    """The nuisances of a good capture (`px` frame pixels per working pixel): slight motion
    and focus error, sensor noise, an exposure spread, sometimes a small glint (RGB) or a
    few saturated pixels (thermal)."""
    lo = GUARD_BANDS
    motion = float(rng.uniform(0.0, lo["motion_px"][0])) * px
    focus = float(rng.uniform(0.0, lo["defocus_px"][0])) * px
    angle = float(rng.uniform(0.0, 180.0))
    if kind == "rgb":
        glints: tuple[Glare, ...] = ()
        if rng.random() < 0.2:
            glints = (Glare(float(rng.uniform(0.1, 0.9)), float(rng.uniform(0.1, 0.9)),
                            float(rng.uniform(0.001, lo["glare_radius"][0])),
                            float(rng.uniform(1.0, 3.0))),)
        return Defects(motion_px=motion, motion_angle_deg=angle, defocus_px=focus,
                       glare=glints,
                       exposure_ev=float(rng.uniform(lo["underexposure_ev"][0],
                                                     lo["overexposure_ev"][0])),
                       noise=float(rng.uniform(0.002, 0.012)))
    return Defects(motion_px=motion, motion_angle_deg=angle, defocus_px=focus,
                   noise=float(rng.uniform(0.03, 0.15)),
                   saturated=float(rng.uniform(0.0, lo["saturated"][0])))


def bad_defects(kind: Kind, defect: str, rng: np.random.Generator,
                 px: float) -> tuple[Defects, float]:
    """A defect of a random strength past its guard band (strength in GUARD_BANDS units)."""
    noise = float(rng.uniform(0.002, 0.012) if kind == "rgb" else rng.uniform(0.03, 0.15))
    angle = float(rng.uniform(0.0, 180.0))
    if defect == "motion_px":
        s = float(rng.uniform(GUARD_BANDS[defect][1], 25.0))
        return Defects(motion_px=s * px, motion_angle_deg=angle, noise=noise), s
    if defect == "defocus_px":
        s = float(rng.uniform(GUARD_BANDS[defect][1], 10.0))
        return Defects(defocus_px=s * px, noise=noise), s
    if defect == "glare_radius":
        s = float(rng.uniform(GUARD_BANDS[defect][1], 0.06))
        spot = Glare(float(rng.uniform(0.15, 0.85)), float(rng.uniform(0.15, 0.85)), s,
                     float(rng.uniform(2.0, 8.0)))
        return Defects(glare=(spot,), noise=noise), s
    if defect == "overexposure_ev":
        s = float(rng.uniform(GUARD_BANDS[defect][1], 3.5))
        return Defects(exposure_ev=s, noise=noise), s
    if defect == "underexposure_ev":
        s = float(rng.uniform(-4.5, GUARD_BANDS[defect][1]))
        return Defects(exposure_ev=s, noise=noise), s
    if defect == "saturated":
        s = float(rng.uniform(GUARD_BANDS[defect][1], 0.4))
        return Defects(saturated=s, noise=noise), s
    if defect == "lens_cap":
        return Defects(lens_cap=True, noise=noise), 1.0
    raise ValueError(f"unknown defect {defect!r}")


RGB_DEFECTS = ("motion_px", "defocus_px", "partial_motion_px", "glare_radius",
               "overexposure_ev", "underexposure_ev")
THERMAL_DEFECTS = ("motion_px", "defocus_px", "partial_motion_px", "saturated", "lens_cap")


def blur_part(frame: NDArray[np.uint8 | np.uint16], length: float, angle_deg: float,
              fraction: float = 0.5) -> NDArray[np.uint8 | np.uint16]:
    """`frame` with its left `fraction` motion-blurred (a smeared lens or a jolt)."""
    if frame.dtype == np.uint8 and frame.ndim == 3:
        linear = optics.srgb_decode(np.asarray(frame, np.uint8))
        blurred = optics.srgb_encode(optics.motion_blur(linear, length, angle_deg))
    else:
        top = float(np.iinfo(frame.dtype).max)
        smeared = optics.motion_blur(frame.astype(np.float32), length, angle_deg)
        blurred = np.clip(np.rint(smeared), 0, top).astype(frame.dtype)
    out = frame.copy()
    cut = int(frame.shape[1] * fraction)
    out[:, :cut] = blurred[:, :cut]
    return out


def labelled_frames(kind: Kind, count: int, seed: int = 0, good_fraction: float = 0.5,
                    sizes: tuple[tuple[int, int], ...] | None = None,
                    ) -> Iterator[LabelledFrame]:
    """`count` labelled captures of `kind`, the same for the same arguments.

    `sizes` (width, height) to draw from; default `RGB_SIZES` / `THERMAL_SIZES`.
    """
    rng = np.random.default_rng([seed, 0 if kind == "rgb" else 1])
    if sizes is None:
        sizes = RGB_SIZES if kind == "rgb" else THERMAL_SIZES
    defects = RGB_DEFECTS if kind == "rgb" else THERMAL_DEFECTS
    working = RGB_WORKING_PX if kind == "rgb" else THERMAL_WORKING_PX
    for _ in range(count):
        width, height = sizes[int(rng.integers(0, len(sizes)))]
        px = frame_px_per_working_px(width, height, working)
        frame_seed = int(rng.integers(0, 2**31))
        bits = 8 if kind == "thermal" and rng.random() < 0.2 else 16
        if rng.random() < good_fraction:
            d = good_defects(kind, rng, px)
            frame = render(kind, width, height, seed=frame_seed, defects=d, bits=bits)
            yield LabelledFrame(frame, kind, True, "none", 0.0, frame_seed)
            continue
        defect = defects[int(rng.integers(0, len(defects)))]
        if defect == "partial_motion_px":
            s = float(rng.uniform(GUARD_BANDS[defect][1], 25.0))
            base = render(kind, width, height, seed=frame_seed, bits=bits)
            frame = blur_part(base, s * px, float(rng.uniform(0.0, 180.0)),
                              float(rng.uniform(0.4, 0.6)))
        else:
            d, s = bad_defects(kind, defect, rng, px)
            frame = render(kind, width, height, seed=frame_seed, defects=d, bits=bits)
        yield LabelledFrame(frame, kind, False, defect, s, frame_seed)
