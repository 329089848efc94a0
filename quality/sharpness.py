"""Sharpness: how much fine detail survives, per direction and per tile of the frame.

Measure. The image is smoothed lightly (Gaussian sigma 1 px: the "light denoise"), then
once more along x only and along y only (to sigma 2 px in that direction). For each
direction d, E1 and E2 are the mean squared derivatives along d before and after the
extra smoothing. A sharp step edge loses half its derivative energy (E2/E1 = 0.5), a
blurred one almost none; the tile score `(1 − √(E2/E1)) / (1 − √½)`, clipped to [0, 1],
is 1 for an ideal step edge (and for thin lines, which lose even more) and falls
towards 0 with blur. Because it is a ratio it
does not depend on contrast, bit depth or exposure, and the 1 px pre-smoothing keeps
sensor noise from passing as detail. Smoothing along one axis at a time makes it
directional: motion blur along x removes x-detail and leaves y-edges sharp; edges that
run along the motion are smooth in that direction and do not fake sharpness (with
isotropic derivatives they did). The frame is cut into tiles (4 across the short side);
a tile's score is its worst direction, and the frame's score is the 25th percentile of
the tiles that hold structure (coarse-scale energy ≥ 5 % of the frame's strongest
tile), so a frame blurred over a quarter or more of its area is caught.

Evidence (300-frame generated sets per kind: good frames with ≤ 2 px motion and ≤ 1 px
defocus, bad frames with ≥ 6 px motion, ≥ 3 px defocus, or half the frame smeared by
≥ 8 px; AUC of good vs blurred / best balanced accuracy; see `bench/bench_quality.py`):

    measure                                   RGB           thermal
    variance of Laplacian (contrast-norm.)    —             0.83 / 0.78
    Laplacian variance after sigma-1 denoise  0.94 / 0.86   0.90 / 0.84
    Tenengrad after denoise                   0.94 / 0.88   0.84 / 0.78
    high-frequency energy fraction            0.94 / 0.86   0.90 / 0.84
    energy ratio, isotropic, whole frame      —             0.90 / 0.83
    energy ratio, isotropic, tiles            0.98 / 0.95   0.98 / 0.96
    energy ratio, directional, tiles (this)   1.00 / 0.99   1.00 / 0.98

Absolute measures (Laplacian, Tenengrad, HF energy) vary with scene texture and noise
more than with blur; whole-frame scores miss half-blurred frames (AUC ≈ 0.8 on those);
a peak-weighted variant and an edge-width (10–90 % rise) estimator were worse on PV
content, which is dense with thin lines and two-step edges (frame next to cell).
Diagonal motion is seen through its x/y projections (≈ 0.7 of its length).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from quality.frames import Grey

FINE_SIGMA = 1.0
COARSE_SIGMA = 2.0
TILES_SHORT_SIDE = 4
TILE_QUANTILE = 0.25
MIN_TILE_ENERGY = 0.05

_EXTRA = float(np.sqrt(COARSE_SIGMA**2 - FINE_SIGMA**2))
_EXTRA_KERNEL = cv2.getGaussianKernel(2 * int(np.ceil(3 * _EXTRA)) + 1, _EXTRA).astype(np.float32)
_ONE = np.ones((1, 1), np.float32)
_IDEAL_EDGE = 1.0 - float(np.sqrt(0.5))  # 1 - sqrt(E2/E1) of a perfect step edge


@dataclass(frozen=True)
class Sharpness:
    """Frame sharpness (0 = no fine detail, 1 = ideal edges) and what it is made of."""

    score: float
    along_x: float      # the same statistic for x-derivatives only
    along_y: float
    median_tile: float  # typical tile: well above `score` when only part is blurred

    def kind_of_blur(self, limit: float) -> str:
        """What a score below `limit` most likely is, in words for the operator.

        Partial: the typical tile passes and the worst quarter is far below it. Motion:
        one direction kept well under two thirds of the other's detail (scenes are
        anisotropic too, so milder differences are just called blur).
        """
        if self.median_tile >= limit and self.score < 0.8 * self.median_tile:
            return "partial blur (part of the frame is smeared)"
        lo, hi = sorted((self.along_x, self.along_y))
        return "motion blur" if lo < 0.6 * hi else "blur"


def smooth(grey: Grey) -> Grey:
    """The light denoise shared by the sharpness and noise measures (sigma 1 px)."""
    return np.asarray(cv2.GaussianBlur(grey, (7, 7), FINE_SIGMA), np.float32)


def _tile_means(image: NDArray[np.float32], rows: int, cols: int) -> NDArray[np.float32]:
    return np.asarray(cv2.resize(image, (cols, rows), interpolation=cv2.INTER_AREA), np.float32)


def _energy(image: Grey, dx: int, dy: int, rows: int, cols: int) -> NDArray[np.float32]:
    derivative = cv2.Sobel(image, cv2.CV_32F, dx, dy, ksize=1)
    return _tile_means(np.asarray(cv2.multiply(derivative, derivative), np.float32), rows, cols)


def tile_grid(height: int, width: int) -> tuple[int, int]:
    """Rows and columns of tiles: 4 across the short side, square-ish tiles."""
    if height <= width:
        return TILES_SHORT_SIDE, max(1, round(TILES_SHORT_SIDE * width / height))
    return max(1, round(TILES_SHORT_SIDE * height / width)), TILES_SHORT_SIDE


def measure(grey: Grey, smoothed: Grey | None = None) -> Sharpness:
    """Sharpness of a working-resolution luminance image (see the module docstring)."""
    fine = smooth(grey) if smoothed is None else smoothed
    rows, cols = tile_grid(*grey.shape)
    coarse_x = np.asarray(cv2.sepFilter2D(fine, cv2.CV_32F, _EXTRA_KERNEL, _ONE), np.float32)
    coarse_y = np.asarray(cv2.sepFilter2D(fine, cv2.CV_32F, _ONE, _EXTRA_KERNEL), np.float32)
    e1 = np.stack([_energy(fine, 1, 0, rows, cols), _energy(fine, 0, 1, rows, cols)])
    e2 = np.stack([_energy(coarse_x, 1, 0, rows, cols), _energy(coarse_y, 0, 1, rows, cols)])
    strongest = float(e2.max())
    if strongest <= 0.0:
        return Sharpness(0.0, 0.0, 0.0, 0.0)
    # A tile holds structure if either direction does. Both directions then count, even
    # a weak one: blur along x empties the x-derivatives, and that must lower the score,
    # not disqualify the evidence.
    valid = e2.max(axis=0) >= MIN_TILE_ENERGY * strongest
    ratio = np.sqrt(e2 / np.maximum(e1, np.float32(1e-30)))
    scores = np.clip((1.0 - ratio) / _IDEAL_EDGE, 0.0, 1.0)[:, valid]
    tiles = scores.min(axis=0)

    def low(values: NDArray[np.float32]) -> float:
        return float(np.quantile(values, TILE_QUANTILE))

    return Sharpness(score=low(tiles), along_x=low(scores[0]), along_y=low(scores[1]),
                     median_tile=float(np.median(tiles)))
