"""Ground seen from above as a function of world position (ENU metres).

The texture is a sum of octaves of value noise on world lattices of spacing
`BASE_SPACING_M · 2^k`, each made crisp by a steep soft threshold (grass clumps, stones and
dry patches have edges at every scale, not band-limited blur). Octave k's lattice repeats
every `LATTICE` points, so four octaves at a time fit a periodic tile; a frame samples the
tiles through its homography. The value at an ENU point does not depend on the frame: two
overlapping frames of the same ground see the same texture. A frame uses the octaves that
it resolves, from the level nearest its finest ground sampling (`level_for`): two frames
whose resolutions differ by more than a factor √2 differ in that finest octave only.

The fine band (4 octaves from the frame's level) is sampled at full resolution, the coarse
band and the material field (grass against dry soil, or light against dark gravel) at an
eighth and upsampled: they hold nothing finer than 16 frame pixels. The material field
has fixed octaves (2–16 m patches) for frames up to about 13 cm/px.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float32]
Matrix = NDArray[np.float64]

BASE_SPACING_M = 0.004      # the finest octave: sub-centimetre grit and blades
LATTICE = 128               # lattice points per octave period
OCTAVES_PER_TILE = 4
TILE_PX = LATTICE * 2 ** (OCTAVES_PER_TILE - 1)
CRISPNESS = 12.0            # slope of the soft threshold (old generator's value)
OCTAVE_WEIGHT = 0.25        # equal contrast per octave
COARSE_STEP = 8             # coarse bands are sampled on every 8th pixel, then upsampled
MIX_LEVEL = 9               # the material field's finest octave: 2 m (patches of 2-16 m)
MAX_LEVEL = 20
STRIP_PX = 256              # full-resolution sampling in strips: tight source patches
_CHANNEL_TEXTURE, _CHANNEL_MIX = 0, 1
# tile values are stored as uint8 around this zero, this many levels per unit
_ZERO, _LEVELS_PER_UNIT = 128.0, 56.0


@dataclass(frozen=True)
class GroundSample:
    """The ground under one frame: texture (zero-mean, about ±1.5; fine + coarse bands)
    and material mix (0..1), H×W float32 each, in the frame's pixels."""

    texture: FloatArray
    mix: FloatArray


def level_for(gsd_m: float) -> int:
    """The octave level whose spacing is nearest `gsd_m` on a log scale."""
    level = round(math.log2(max(gsd_m, 1e-9) / BASE_SPACING_M))
    return int(min(max(level, 0), MAX_LEVEL))


def spacing_m(level: int) -> float:
    return BASE_SPACING_M * 2.0**level


def _periodic_upsample(lattice: FloatArray, factor: int) -> FloatArray:
    """Cubic interpolation of a periodic lattice to `factor` samples per lattice step,
    sample x lying exactly at lattice coordinate x / factor."""
    pad = 3
    padded = np.pad(lattice, pad, mode="wrap")
    size = lattice.shape[0] * factor
    inverse = np.array([[1.0 / factor, 0.0, pad], [0.0, 1.0 / factor, pad]])
    out = cv2.warpAffine(padded, inverse, (size, size),
                         flags=cv2.INTER_CUBIC | cv2.WARP_INVERSE_MAP)
    return np.asarray(out, np.float32)


@lru_cache(maxsize=48)  # 1 MB each: a few worlds at a few altitudes
def tile(world_seed: int, level: int, channel: int) -> NDArray[np.uint8]:
    """Octaves `level`..`level`+3 of one channel, sampled at `spacing_m(level)` over one
    period (TILE_PX square; uint8 around `_ZERO`). Tile sample (x, y) lies at ENU
    (x, y) · spacing, modulo the period."""
    total = np.zeros((TILE_PX, TILE_PX), np.float32)
    for j in range(OCTAVES_PER_TILE):
        octave = level + j
        rng = np.random.default_rng([world_seed, channel, octave])
        lattice = rng.random((LATTICE, LATTICE), dtype=np.float32) - np.float32(0.5)
        crisp = np.tanh(CRISPNESS * _periodic_upsample(lattice, 2**j)) * np.float32(OCTAVE_WEIGHT)
        reps = TILE_PX // crisp.shape[0]
        total += np.tile(crisp, (reps, reps)) if reps > 1 else crisp
    stored = np.clip(np.rint(total * _LEVELS_PER_UNIT + _ZERO), 0, 255)
    return np.asarray(stored, np.uint8)


def _patch(source: NDArray[np.uint8], x0: int, y0: int, width: int,
           height: int) -> NDArray[np.uint8]:
    """The periodic `source` over tile columns x0..x0+width, rows y0..y0+height (a view
    when the patch does not wrap)."""
    period = source.shape[0]
    sx, sy = x0 % period, y0 % period
    if sx + width <= period and sy + height <= period:
        return source[sy:sy + height, sx:sx + width]
    rows = np.arange(sy, sy + height) % period
    band = source[rows]  # whole periods of columns: tiled by block copies below
    reps = (sx + width) // period + 1
    return np.ascontiguousarray(np.tile(band, (1, reps))[:, sx:sx + width])


def _sample(source: NDArray[np.uint8], spacing: float, image_from_world: Matrix,
            width: int, height: int, *, out: FloatArray | None = None) -> FloatArray:
    """A periodic tile seen through `image_from_world` (OpenCV pixel centres), W×H float32
    in texture units (into `out` if given). Sampled in horizontal strips so each source
    patch stays tight."""
    world_from_image = np.linalg.inv(image_from_world)
    tile_from_world = np.diag([1.0 / spacing, 1.0 / spacing, 1.0])
    tile_from_image = tile_from_world @ world_from_image
    image_from_tile = np.linalg.inv(tile_from_image)
    if out is None:
        out = np.empty((height, width), np.float32)
    for top in range(0, height, STRIP_PX):
        rows = min(STRIP_PX, height - top)
        corners = np.array([[-1.0, top - 1.0, 1.0], [width, top - 1.0, 1.0],
                            [width, top + rows, 1.0], [-1.0, top + rows, 1.0]])
        mapped = corners @ tile_from_image.T
        xy = mapped[:, :2] / mapped[:, 2:3]
        x0, y0 = (math.floor(v) - 2 for v in xy.min(axis=0))
        x1, y1 = (math.ceil(v) + 3 for v in xy.max(axis=0))
        patch = _patch(source, x0, y0, x1 - x0, y1 - y0)
        strip_from_patch = (np.array([[1.0, 0.0, 0.0], [0.0, 1.0, -top], [0.0, 0.0, 1.0]])
                            @ image_from_tile
                            @ np.array([[1.0, 0.0, x0], [0.0, 1.0, y0], [0.0, 0.0, 1.0]]))
        warped = cv2.warpPerspective(patch, strip_from_patch, (width, rows),
                                     flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        strip = out[top:top + rows]
        np.subtract(warped, np.float32(_ZERO), out=strip, dtype=np.float32)
        strip *= np.float32(1.0 / _LEVELS_PER_UNIT)
    return out


def _coarse(source: NDArray[np.uint8], spacing: float, image_from_world: Matrix,
            width: int, height: int) -> FloatArray:
    """As `_sample`, on every COARSE_STEP-th pixel of a W×H frame."""
    step = COARSE_STEP
    small_w, small_h = -(-width // step), -(-height // step)
    # small pixel centre i sits on full-resolution pixel centre step·i + (step − 1)/2
    centre = (step - 1) / 2.0
    small_from_full = np.array([[1.0 / step, 0.0, -centre / step],
                                [0.0, 1.0 / step, -centre / step], [0.0, 0.0, 1.0]])
    return _sample(source, spacing, small_from_full @ image_from_world, small_w, small_h)


def _upsample(small: FloatArray, width: int, height: int, out: FloatArray) -> FloatArray:
    """A coarse sampling (`_coarse`) linearly interpolated back to W×H pixels, into `out`."""
    step = COARSE_STEP
    centre = (step - 1) / 2.0
    small_from_full = np.array([[1.0 / step, 0.0, -centre / step],
                                [0.0, 1.0 / step, -centre / step]])
    cv2.warpAffine(small, small_from_full, (width, height), dst=out,
                   flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                   borderMode=cv2.BORDER_REPLICATE)
    return out


def sample_ground(image_from_world: Matrix, width: int, height: int, gsd_m: float, *,
                  world_seed: int, fine_weight: float = 1.0,
                  coarse_weight: float = 1.0) -> GroundSample:
    """The ground texture and material mix a frame sees (`image_from_world` maps ENU
    (east, north, 1) to OpenCV pixel centres; `gsd_m` is the frame's finest sampling).
    The texture is `fine_weight` times the fine band plus `coarse_weight` times the
    coarse one. Two full-size arrays, both returned: the rest is worked in place or small."""
    level = level_for(gsd_m)
    texture = _sample(tile(world_seed, level, _CHANNEL_TEXTURE), spacing_m(level),
                      image_from_world, width, height)
    coarse_level = level + OCTAVES_PER_TILE
    coarse = _coarse(tile(world_seed, coarse_level, _CHANNEL_TEXTURE),
                     spacing_m(coarse_level), image_from_world, width, height)
    mix = _upsample(coarse, width, height, np.empty((height, width), np.float32))
    if fine_weight != 1.0:
        texture *= np.float32(fine_weight)
    cv2.scaleAdd(mix, coarse_weight, texture, dst=texture)
    # the same field for every frame finer than ~13 cm/px; coarser frames move it up so
    # that it still holds nothing finer than the coarse sampling
    mix_level = max(MIX_LEVEL, coarse_level)
    field = _coarse(tile(world_seed, mix_level, _CHANNEL_MIX), spacing_m(mix_level),
                    image_from_world, width, height)
    # smooth transitions between materials over a few metres (dry patches in grass)
    field = np.clip(field * np.float32(1.6) + np.float32(0.5), 0.0, 1.0).astype(np.float32)
    return GroundSample(texture=texture, mix=_upsample(field, width, height, mix))
