"""`assess`: score one capture and give the verdict. Pure, no I/O, thread-safe.

Every step works on the working-resolution image (`quality.frames`), and the heavy
work is OpenCV calls, which release the GIL: the agent runs this in a worker thread
while its event loop keeps going. No module state is written after import.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from quality import exposure, glare, sharpness
from quality.frames import Kind, Working, check_frame, working
from quality.report import QualityReport
from quality.thresholds import RgbThresholds, ThermalThresholds, Thresholds, defaults


def rgb_scores(w: Working) -> tuple[dict[str, float], sharpness.Sharpness]:
    assert w.colour is not None
    blur = sharpness.measure(w.grey)
    spots = glare.measure(w.colour, w.grey)
    light = exposure.rgb_exposure(w.grey)
    scores = {
        "sharpness": blur.score,
        "glare_area": spots.area,
        "glare_blob": spots.largest,
        "brightness": light.brightness,
        "clipped_high": light.clipped_high,
        "clipped_low": light.clipped_low,
    }
    return scores, blur


def thermal_scores(w: Working) -> tuple[dict[str, float], sharpness.Sharpness]:
    assert w.raw is not None
    smoothed = sharpness.smooth(w.grey)
    blur = sharpness.measure(w.grey, smoothed, sharpness.MIN_TILE_ENERGY_THERMAL,
                             sharpness.TILE_QUANTILE_THERMAL)
    signal = exposure.thermal_exposure(w.raw, w.grey, smoothed)
    scores = {
        "sharpness": blur.score,
        "dynamic_range": signal.dynamic_range,
        "clipped_high": signal.clipped_high,
        "clipped_low": signal.clipped_low,
    }
    return scores, blur


def _blur_reason(blur: sharpness.Sharpness, limit: float) -> str:
    return f"{blur.kind_of_blur(limit)}: sharpness {blur.score:.2f} < {limit:.3g}"


def _reason(key: str, value: float, limit: float, kind: Kind) -> str:
    """Words for one broken threshold (`key` is the threshold's name)."""
    thermal = kind == "thermal"
    texts = {
        "max_glare_area": f"sun glare: {value:.2%} of the frame > {limit:.2%}",
        "max_glare_blob": f"sun glare: a glare spot covers {value:.2%} of the frame "
                          f"> {limit:.2%}",
        "min_brightness": f"underexposed: brightness {value:.2f} < {limit:.2f}",
        "max_brightness": f"overexposed: brightness {value:.2f} > {limit:.2f}",
        "max_clipped_high": (f"saturated sensor: {value:.1%} of pixels at the top count "
                             f"> {limit:.1%}") if thermal else
                            f"overexposed: {value:.1%} clipped highlights > {limit:.1%}",
        "max_clipped_low": (f"clipped at the bottom count: {value:.1%} of pixels "
                            f"> {limit:.1%}") if thermal else
                           f"underexposed: {value:.1%} crushed shadows > {limit:.1%}",
        "min_dynamic_range": f"flat frame (lens cap, NUC shutter or no scene): dynamic "
                             f"range {value:.1f} < {limit:g} noise sigmas",
    }
    return texts.get(key, f"{key}: {value:.3g} beyond {limit:.3g}")


def _reasons(kind: Kind, scores: dict[str, float], blur: sharpness.Sharpness,
             t: Thresholds) -> list[str]:
    reasons = []
    broken = t.violations(scores)
    keys = {limit.key for limit in broken}
    for limit in broken:
        bound = getattr(t, limit.key)
        if limit.key == "max_glare_blob" and "max_glare_area" in keys:
            continue  # one glare reason is enough
        if limit.key == "min_sharpness":
            reasons.append(_blur_reason(blur, bound))
        else:
            reasons.append(_reason(limit.key, scores[limit.score], bound, kind))
    return reasons


def scores_of(frame: NDArray[np.generic], kind: Kind) -> dict[str, float]:
    """The scores alone (what calibration works on); same validation as `assess`."""
    w = working(check_frame(frame, kind), kind)
    return (rgb_scores(w) if kind == "rgb" else thermal_scores(w))[0]


def assess(frame: NDArray[np.generic], kind: Kind,
           thresholds: Thresholds | None = None) -> QualityReport:
    """Score a capture and judge it.

    `frame`: RGB H×W×3 uint8 (any channel order), or thermal H×W uint8/uint16 counts.
    `thresholds`: the kind's threshold record; None means the documented defaults.
    Raises ValueError for an unknown kind, a bad array or thresholds of the other kind.
    """
    valid = check_frame(frame, kind)
    t = defaults(kind) if thresholds is None else thresholds
    expected = RgbThresholds if kind == "rgb" else ThermalThresholds
    if not isinstance(t, expected):
        raise ValueError(f"thresholds for {kind} frames must be {expected.__name__}, "
                         f"got {type(t).__name__}")
    w = working(valid, kind)
    scores, blur = rgb_scores(w) if kind == "rgb" else thermal_scores(w)
    reasons = _reasons(kind, scores, blur, t)
    return QualityReport(ok=not reasons, kind=kind, scores=scores, reasons=reasons)
