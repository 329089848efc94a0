"""Exposure: clipped highlights and shadows, mean level; thermal range and saturation.

RGB (8-bit display values): `brightness` is the mean luminance (0–1); `clipped_high`
and `clipped_low` are the fractions of pixels at the ends of the range (luminance
≥ 250 or ≤ 5 of 255). Overexposure shows as a high mean and a large clipped fraction,
underexposure as a low mean (display gamma keeps true black rare, so crushed shadows
alone are a weak sign).

Thermal (raw counts, 8 or 16 bit): there is no "right" mean level, so the checks are
about the usable signal. `dynamic_range` is the 1st–99th percentile span in units of
the frame's own noise (estimated in its flattest blocks): a real scene spans tens to
hundreds of noise sigmas, a lens cap or a closed NUC shutter about five (the span of
pure Gaussian noise is 4.65 sigma). The measure needs no camera constants and is the
same for 8-bit auto-gain previews (which stretch a flat frame's noise to full scale).
`clipped_high`/`clipped_low` are the fractions of pixels piled up on the frame's top
or bottom count: a saturated sensor shows a spike there, a natural histogram tail
does not (the top count must hold at least four times the mean count per level of the
band just below it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from quality.frames import Grey
from quality.scratch import buffer
from quality.sharpness import FINE_SIGMA, SMOOTH_KSIZE

HIGH_LEVEL = 250.0 / 255.0
LOW_LEVEL = 5.0 / 255.0
NOISE_BLOCK_PX = 16
NOISE_QUANTILE = 0.1
SPIKE_RATIO = 4.0
BAND_FRACTION = 1.0 / 64.0

# Variance of (I - G1*I) for unit white noise, G1 the sigma-1 Gaussian of `smooth`.
_G1 = cv2.getGaussianKernel(SMOOTH_KSIZE, FINE_SIGMA)
_G1_2D = (_G1 @ _G1.T).astype(np.float64)
_CENTRE = SMOOTH_KSIZE // 2
_RESIDUAL_GAIN = float(1.0 - 2.0 * _G1_2D[_CENTRE, _CENTRE] + (_G1_2D**2).sum())


@dataclass(frozen=True)
class RgbExposure:
    brightness: float
    clipped_high: float
    clipped_low: float


@dataclass(frozen=True)
class ThermalExposure:
    dynamic_range: float  # (p99 - p1) / noise sigma
    clipped_high: float
    clipped_low: float
    noise: float          # noise sigma, counts
    span: float           # p99 - p1, counts


def rgb_exposure(grey: Grey) -> RgbExposure:
    """Exposure scores of an 8-bit luminance image (values 0–255)."""
    n = grey.size
    high = cv2.countNonZero(cv2.inRange(grey, HIGH_LEVEL * 255.0, np.inf))
    low = cv2.countNonZero(cv2.inRange(grey, -np.inf, LOW_LEVEL * 255.0))
    return RgbExposure(float(cv2.mean(grey)[0]) / 255.0, high / n, low / n)


def noise_sigma(grey: Grey, smoothed: Grey) -> float:
    """Sensor noise sigma from the flattest blocks of the fine residual (never below the
    quantisation floor of 1/sqrt(12) level)."""
    power = buffer("residual", grey.shape)
    np.subtract(grey, smoothed, out=power)
    np.multiply(power, power, out=power)
    rows = max(1, grey.shape[0] // NOISE_BLOCK_PX)
    cols = max(1, grey.shape[1] // NOISE_BLOCK_PX)
    blocks = cv2.resize(power, (cols, rows), interpolation=cv2.INTER_AREA)
    flat = np.asarray(blocks, np.float32).ravel()
    k = int(NOISE_QUANTILE * (flat.size - 1))
    variance = float(np.partition(flat, k)[k]) / _RESIDUAL_GAIN
    return max(math.sqrt(max(variance, 0.0)), 1.0 / math.sqrt(12.0))


def _percentiles(raw: NDArray[np.uint8 | np.uint16]) -> tuple[float, float]:
    step = max(1, int(np.sqrt(raw.size / 10000)))  # ~10-20k samples: ±0.1-0.2 % rank
    sample = raw[::step, ::step].ravel()
    lo_i, hi_i = int(0.01 * (sample.size - 1)), int(0.99 * (sample.size - 1))
    part = np.partition(sample, (lo_i, hi_i))
    return float(part[lo_i]), float(part[hi_i])


def _pile_up(raw: NDArray[np.uint8 | np.uint16], value: float, band: float,
             upward: bool) -> float:
    """Fraction of pixels exactly at `value` if they stand out as a spike: at least
    `SPIKE_RATIO` times the mean count per level in the band beside it."""
    at = cv2.countNonZero(cv2.inRange(raw, value, value))
    lo, hi = (value - band, value - 1) if upward else (value + 1, value + band)
    beside = cv2.countNonZero(cv2.inRange(raw, lo, hi))
    return at / raw.size if at >= SPIKE_RATIO * beside / band else 0.0


def thermal_exposure(raw: NDArray[np.uint8 | np.uint16], grey: Grey,
                     smoothed: Grey) -> ThermalExposure:
    """Exposure scores of a single-channel thermal frame in counts."""
    p1, p99 = _percentiles(raw)
    lo, hi, _, _ = cv2.minMaxLoc(raw)
    # pile-up fractions need no more than a quarter of the pixels (contiguous: OpenCV
    # would copy a strided view on every call)
    sample = np.ascontiguousarray(raw[::2, ::2])
    top = float(np.iinfo(raw.dtype).max)
    band = max(1.0, np.floor((hi - lo) * BAND_FRACTION))
    sigma = noise_sigma(grey, smoothed)
    span = p99 - p1
    return ThermalExposure(
        dynamic_range=span / sigma,
        # a constant frame is flat, and clipped only if stuck at an end of the range
        clipped_high=_pile_up(sample, hi, band, True) if hi > lo else float(hi == top),
        clipped_low=_pile_up(sample, lo, band, False) if hi > lo else float(lo == 0),
        noise=sigma,
        span=span,
    )
