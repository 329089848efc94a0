"""Sharpness: how much fine detail survives, per direction and per tile of the frame.

Measure. The image is smoothed lightly (a 5×5 Gaussian, sigma 1 px: the light
denoise), then once more along x only and along y only (to sigma 2 px in that
direction). For each direction, E1 and E2 are the mean squared derivatives along it
before and after the extra smoothing. A sharp step edge keeps E2/E1 = 0.5, a blurred one
nearly all its energy; the tile score `(1 − √(E2/E1)) / (1 − √½)` is 1 for an ideal
step edge, above 1 where thin lines dominate (they lose even more), and falls towards 0
with blur (the real RGB frame: 1.27; with 6 px of motion at 1000 px: 0.71). Being a
ratio, it does not depend on contrast, exposure or bit depth, and the pre-smoothing
keeps sensor noise from passing for detail. Smoothing one axis at a time makes it
directional: motion along x removes x-detail and leaves y-edges sharp, and edges that
run along the motion are smooth in that direction, so they cannot fake sharpness (with
isotropic derivatives they did). The frame is cut into tiles (4 across the short
side); a tile scores its worse direction, and the frame scores the 25th percentile of
the tiles that hold structure in colour frames, the 20th in thermal ones (coarse-scale
energy, in either direction, at least 10 % of the strongest tile's in colour frames, 5 % in
thermal ones), so a frame blurred over a quarter (a fifth) or more of its area is caught.

Tile borders. E1 is taken from the squared fine derivatives smoothed along their own
axis (a Gaussian of variance extra²/2), which shares an edge's energy between neighbouring
tiles exactly as the extra smoothing shares E2's (exact for Gaussian edges). Without it, a
tile beside an edge lying a pixel or two past its border got the tail of the coarse
derivative and none of the fine one, and read as blurred: on thermal views shot along
a plan's passes (nadir, rows parallel to the image's columns, so such an edge runs down
a whole tile column) that failed clean frames as partial blur, 1.2 % of them with the
heading held (3.0 % of clean frames with no flight nuisances, 0.7 % at ±0.5°), none now;
recall on the same views, on the random-pose views and on the real frames is unchanged.

Why the 20th percentile for thermal (with `min_sharpness` 0.44 instead of 0.45 at the 25th):
on views rendered from generated plants through the 640×512 thermal camera, 19 of the 28
missed degraded frames (of 1000) were smeared over part of the frame, 9–25 px, and scored
0.50–0.82 at the 25th percentile. At the 20th with 0.44 the rendered set's recall is 0.956
(was 0.946) with false rejects unchanged at 0.2 %; a second rendered set of other seeds
gives 0.956 with none; the generated thermal set keeps 1.6 % false rejects and catches
97.9 % (was 97.1 %); the real frames all pass as captured (lowest 0.638) and all fail
blurred (highest 0.353).

Why 10 % for colour (it was 5 %): a tile with little structure next to the frame's modules
is judged by whatever little it holds, and on bare soil, a track's edge or a gravel path
that is soft by nature (ramps over several pixels: a moisture gradient, grass encroaching
on a path). Such tiles read as blurred, and when they are a quarter of the voting tiles
the frame was rejected as "partial blur": 3.0 % of clean 640×512 generated RGB frames at
5 %, 0.8 % at 10 % (the smear of a half-frame that holds only bare ground is then no longer
seen: a smear over the modules still is). Thermal stays at 5 %: its ground is nearly
isothermal against modules 5–20 K warmer, so its weak tiles hold faint texture and noise,
not soft edges, and they carry the blur of frames the modules fill only partly (at 10 %,
8 px of vertical motion on the real Quad-Cropper frame scores 0.445 instead of 0.35, at
the 0.45 limit; false rejects on rendered thermal views stay at 0–0.2 % either way).
The price is in the row of the table above: the half-smeared frames whose smear covers
only weak tiles now pass. `python -m bench bench_quality` prints the false rejects and
recall before and after, per defect, on generated frames, on views rendered from
generated plants and on the real frames.

Evidence (`python -m bench bench_quality`: 200 generated frames per kind, good ones with
≤ 2 px motion and ≤ 1 px defocus against ≥ 6 px motion, ≥ 3 px defocus or half the
frame smeared by ≥ 8 px; AUC / best balanced accuracy):

    measure                                   RGB            thermal
    variance of Laplacian (contrast-norm.)    0.873 / 0.843  0.816 / 0.790
    Laplacian variance after sigma-1 denoise  0.932 / 0.868  0.861 / 0.810
    Tenengrad after denoise                   0.946 / 0.886  0.832 / 0.756
    high-frequency energy fraction            0.951 / 0.901  0.851 / 0.786
    energy ratio, isotropic, whole frame      0.867 / 0.816  0.873 / 0.863
    energy ratio, isotropic, tiles            0.957 / 0.903  0.940 / 0.903
    energy ratio, directional, tiles (this)   0.965 / 0.942  0.989 / 0.958
    (with the former 5 % tile floor in RGB)   0.984 / 0.951

Absolute measures (Laplacian, Tenengrad, HF energy) follow scene texture and noise more
than blur; whole-frame scores miss half-smeared frames. Also tried and dropped: peak-
weighted energies, noise-compensated energies, orientation-binned gradients and a
three-scale estimate (no better, or worse), and an edge-width (10–90 % rise) estimator
(AUC ≈ 0.8: PV content is dense with thin lines and two-step edges, frame next to cell).

Known limits: the sharp level depends on content (thin bright lines read above 1, a
frame of nothing but soft ground near 0.7), which is why `calibrate` exists; diagonal
motion is seen through its x/y projections (≈ 0.7 of its length); a box-shaped smear
longer than the cell pitch of a periodic grid regains a little contrast (scores stop
falling, but stay far below the thresholds); motion along the rows on thermal views
shot along a pass (the flight direction) leaves the module frames' thin lines as pulses
with sharp ends, so it is seen late: 8 px over the whole frame fails 15 % (tracker) to
45 % (fixed-tilt) of such views, 12 px 90 % (the same before the tile-border fix).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from quality.frames import Grey
from quality.scratch import buffer

FINE_SIGMA = 1.0
COARSE_SIGMA = 2.0
TILES_SHORT_SIDE = 4
TILE_QUANTILE_RGB = 0.25
TILE_QUANTILE_THERMAL = 0.20
MIN_TILE_ENERGY_RGB = 0.10
MIN_TILE_ENERGY_THERMAL = 0.05

_EXTRA = float(np.sqrt(COARSE_SIGMA**2 - FINE_SIGMA**2))
_EXTRA_KERNEL = cv2.getGaussianKernel(9, _EXTRA).astype(np.float32)  # ±2.3 sigma
# E1's squared derivatives are spread as far as the extra smoothing spreads E2's (see
# `_energy`): for a Gaussian edge of width s, the squared fine derivative has variance s²/2,
# the squared coarse one (s² + extra²)/2, so a Gaussian of variance extra²/2 matches them
_SPREAD_KERNEL = cv2.getGaussianKernel(9, _EXTRA / float(np.sqrt(2.0))).astype(np.float32)
SMOOTH_KSIZE = 5  # ±2 sigma
_ONE = np.ones((1, 1), np.float32)
_IDEAL_EDGE = 1.0 - float(np.sqrt(0.5))  # 1 - sqrt(E2/E1) of a perfect step edge


@dataclass(frozen=True)
class Sharpness:
    """Frame sharpness (0 = no fine detail, 1 = ideal step edges) and its parts."""

    score: float
    along_x: float      # the same statistic for x-derivatives only
    along_y: float
    median_tile: float  # typical tile: well above `score` when only part is blurred

    def kind_of_blur(self, limit: float) -> str:
        """What a score below `limit` most likely is, in words for the operator.

        Partial: the typical tile passes well and the worst quarter is far below it. Motion:
        one direction kept under 60 % of the other's detail. This is a hint, not a
        diagnosis: PV scenes are anisotropic themselves, so strong defocus can read as
        motion and diagonal motion as plain blur.
        """
        if self.median_tile >= 1.2 * limit and self.score < 0.8 * self.median_tile:
            return "partial blur (part of the frame is smeared)"
        if self.along_x < 0.6 * self.along_y:
            return "motion blur (horizontal)"
        if self.along_y < 0.6 * self.along_x:
            return "motion blur (vertical)"
        return "blur"


def smooth(grey: Grey) -> Grey:
    """The light denoise shared by the sharpness and noise measures (sigma 1 px); a
    per-thread scratch buffer."""
    out = buffer("fine", grey.shape)
    cv2.GaussianBlur(grey, (SMOOTH_KSIZE, SMOOTH_KSIZE), FINE_SIGMA, dst=out)
    return out


def _tile_means(image: NDArray[np.float32], rows: int, cols: int,
                spread_axis: int | None = None) -> NDArray[np.float32]:
    """Mean of each tile (the remainder rows/columns beyond whole tiles are left out).

    Column sums per band of tile rows (`cv2.reduce`) then a tiny reshape: an area resize
    to the tile grid does the same but takes 10–20× longer at non-integer factors.
    `spread_axis` 1 (x) or 0 (y): the image as smoothed along that axis by
    `_SPREAD_KERNEL` (borders reflected, as a 2-D filter would), done on the band sums,
    where it costs next to nothing.
    """
    h, w = image.shape[0] // rows, image.shape[1] // cols
    out = np.empty((rows, cols), np.float64)
    if spread_axis == 0:
        for c in range(cols):
            # float32 row sums of at most a few hundred values lose < 1e-5 relative
            band = cv2.reduce(image[:, c * w:(c + 1) * w], 1, cv2.REDUCE_SUM,
                              dtype=cv2.CV_32F)
            band = cv2.sepFilter2D(band, cv2.CV_32F, _ONE, _SPREAD_KERNEL)
            out[:, c] = np.asarray(band[: rows * h, 0], np.float64).reshape(rows, h).sum(axis=1)
        return np.asarray(out / (h * w), np.float32)
    for r in range(rows):
        band = cv2.reduce(image[r * h:(r + 1) * h], 0, cv2.REDUCE_SUM, dtype=cv2.CV_32F)
        if spread_axis == 1:
            band = cv2.sepFilter2D(band, cv2.CV_32F, _SPREAD_KERNEL, _ONE)
        out[r] = np.asarray(band[0, : cols * w], np.float64).reshape(cols, w).sum(axis=1)
    return np.asarray(out / (h * w), np.float32)


def _energy(image: Grey, along_x: bool, rows: int, cols: int,
            spread: bool = False) -> NDArray[np.float32]:
    """Tile means of the squared central difference along x or y.

    `spread` (for the fine image): the squared derivatives are first smoothed along the
    same axis so that an edge shares its energy between neighbouring tiles as the
    coarse image's does. Without it, an edge a pixel or two past a tile's border leaves
    the tile only the tail of its coarse derivative and none of its fine one: a tile of
    flat ground beside a table's edge then read as blurred (rows parallel to the image's
    columns, as on every pass along the rows, put such edges along whole tile columns).
    """
    h, w = image.shape
    if along_x:
        derivative = buffer("dx", (h, w - 2))
        np.subtract(image[:, 2:], image[:, :-2], out=derivative)
    else:
        derivative = buffer("dy", (h - 2, w))
        np.subtract(image[2:, :], image[:-2, :], out=derivative)
    np.multiply(derivative, derivative, out=derivative)
    return _tile_means(derivative, rows, cols, (1 if along_x else 0) if spread else None)


def quantile(values: NDArray[np.float32], q: float) -> float:
    """Linear-interpolated quantile; np.quantile costs ~0.1 ms of overhead per call."""
    ordered = np.sort(values, axis=None)
    position = q * (ordered.size - 1)
    low = int(position)
    high = min(low + 1, ordered.size - 1)
    return float(ordered[low] + (position - low) * (ordered[high] - ordered[low]))


def tile_grid(height: int, width: int) -> tuple[int, int]:
    """Rows and columns of tiles: 4 across the short side, square-ish tiles."""
    if height <= width:
        return TILES_SHORT_SIDE, max(1, round(TILES_SHORT_SIDE * width / height))
    return max(1, round(TILES_SHORT_SIDE * height / width)), TILES_SHORT_SIDE


def measure(grey: Grey, smoothed: Grey | None = None,
            min_tile_energy: float = MIN_TILE_ENERGY_RGB,
            tile_quantile: float = TILE_QUANTILE_RGB, spread: bool = True) -> Sharpness:
    """Sharpness of a working-resolution luminance image (see the module docstring);
    `min_tile_energy` is the structure a tile needs, relative to the strongest tile, to
    vote, and the frame scores the `tile_quantile` of the voting tiles; `spread=False` is
    the former measure (tile borders not matched between the scales: benchmarks only)."""
    fine = smooth(grey) if smoothed is None else smoothed
    rows, cols = tile_grid(*grey.shape)
    coarse = buffer("coarse", grey.shape)
    e1 = np.stack([_energy(fine, True, rows, cols, spread),
                   _energy(fine, False, rows, cols, spread)])
    cv2.sepFilter2D(fine, cv2.CV_32F, _EXTRA_KERNEL, _ONE, dst=coarse)
    e2x = _energy(coarse, True, rows, cols)
    cv2.sepFilter2D(fine, cv2.CV_32F, _ONE, _EXTRA_KERNEL, dst=coarse)
    e2 = np.stack([e2x, _energy(coarse, False, rows, cols)])
    strongest = float(e2.max())
    if strongest <= 0.0:
        return Sharpness(0.0, 0.0, 0.0, 0.0)
    # A tile holds structure if either direction does. Both directions then count, even
    # a weak one: blur along x empties the x-derivatives, and that must lower the score,
    # not disqualify the evidence.
    valid = e2.max(axis=0) >= min_tile_energy * strongest
    ratio = np.sqrt(e2 / np.maximum(e1, np.float32(1e-30)))
    scores = np.maximum((1.0 - ratio) / _IDEAL_EDGE, 0.0)[:, valid]
    tiles = scores.min(axis=0)

    return Sharpness(score=quantile(tiles, tile_quantile),
                     along_x=quantile(scores[0], tile_quantile),
                     along_y=quantile(scores[1], tile_quantile),
                     median_tile=quantile(tiles, 0.5))
